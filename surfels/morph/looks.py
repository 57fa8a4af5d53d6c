"""Colors and named attributes through the morph (issue 23 item 4, thesis §10).

The thesis ends wishing for "a texture map interpolation from the initial to the final
system ... as the morphing process proceeds". Here every particle carries a *look*: its
RGB color and the float attributes both systems have, stacked as the C columns of one
row. A particle blends from its **origin** look (the source's, or its parent's for a
newborn) to its **target** look (the mean look of its destination set) by its own
**blend fraction** w in [0, 1]::

    look = origin + w (target - origin)

w is driven by the particle's own progress, the measure that moves it, not by the
iteration count: the share of the way its set has come, in the frame as shown (the
macro transform at its current fraction, thesis §4.0, plus the micro morph's EQ 3),

    progress = (D - r) / (D - tol),  clipped to [0, 1],

where r is the distance from the shown centre of the particle's source set to its
destination set's centre, D that distance when the particle started (its trip) and tol
the convergence tolerance (``MorphParams.tolerance_r`` x r(1,1) x its size), so w is 1
once the set is within the tolerance. w never falls (a set pushed back keeps its blend).
A newborn takes its parent set's origin, target and w, and its trip is chosen so that
its progress at birth is that w (it goes on from its parent's blend, not from 0). A
particle that starts within the tolerance of its destination set (nothing to travel)
takes the target look at the first iteration. A converged morph's frames show the
destination's looks exactly (w = 1: ``MorphLooks.paint(..., done=True)``).

A side without colors counts as colored :data:`UNCOLORED` (the color a lone system is
drawn with by default, the ``system`` palette's first), so a colored sphere morphs into
an uncolored torus by fading to it and an uncolored sphere takes a colored mesh's
colors. Attributes blend where both systems have them; one only the source has is
carried as it is (births take their nearest particle's value, ``ParticleSystem.add``);
one only the destination has is not carried. A morph of two systems without looks
builds no state and costs nothing (``MorphLooks.start`` returns None).

All functions are vectorized over particles and sets (numpy, no per-particle loops),
or compiled (numba: the per-iteration remaining distances).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import ValidationError
from ..render.colors import PALETTE
from ..system import R11, ParticleSystem
from .graph import _set_sums
from .micro import set_means

UNCOLORED = tuple(float(c) for c in PALETTE[0])
"""RGB in [0, 1] a side without colors counts as: ``render.colors.PALETTE[0]``, the
color the default renderer (``color="system"``) gives a lone system."""


# ---------------------------------------------------------------- pure functions
@njit(cache=True)
def remaining_distances(pair_of, positions, dst_center, m, pivot, c):
    """(N,) distance from the shown centre of each particle's source set to its
    destination set's centre, nan for a particle in no pair.

    Args:
        pair_of: (N,) int64 pair of each particle (-1: none).
        positions: (N, 3) positions in the aligned frame.
        dst_center: (P, 3) destination set centres.
        m, pivot, c: the macro's display map (``MacroTransform.display_map``): a set
            centre x is shown at (x - pivot) m^T + c.
    """
    n, p = pair_of.shape[0], dst_center.shape[0]
    cnt, sums = _set_sums(pair_of, positions, p)   # (set_means' sums, in its order)
    r = np.empty(p)
    for q in range(p):
        k = max(cnt[q], 1.0)
        x0 = sums[q, 0] / k - pivot[0]
        x1 = sums[q, 1] / k - pivot[1]
        x2 = sums[q, 2] / k - pivot[2]
        d2 = 0.0
        for a in range(3):
            d = x0 * m[a, 0] + x1 * m[a, 1] + x2 * m[a, 2] + c[a] - dst_center[q, a]
            d2 += d * d
        r[q] = math.sqrt(d2)
    out = np.full(n, np.nan)
    for i in range(n):
        if pair_of[i] >= 0:
            out[i] = r[pair_of[i]]
    return out


def look_matrix(system: ParticleSystem, colored: bool, names: list[str]) -> np.ndarray:
    """A system's looks as one (N, C) float64 matrix.

    Args:
        system: the particle system.
        colored: whether the first three columns are RGB (a system without colors gives
            :data:`UNCOLORED` there).
        names: the named attributes of the next columns, in order (each must exist).

    Returns:
        (N, C) with C = 3 colored + len(names).
    """
    cols = []
    if colored:
        cols.append(np.broadcast_to(UNCOLORED, (system.n, 3)) if system.colors is None
                    else system.colors)
    cols.extend(system.attributes[a][:, None] for a in names)
    if not cols:
        return np.zeros((system.n, 0))
    return np.concatenate([np.asarray(c, dtype=np.float64) for c in cols], axis=1)


def set_looks(dst_pair: np.ndarray, dst_look: np.ndarray, n_pairs: int) -> np.ndarray:
    """(P, C) mean look of each destination set (zeros for a set with none).

    Args:
        dst_pair: (Nd,) pair of each destination particle (-1: none).
        dst_look: (Nd, C) destination looks.
        n_pairs: P.
    """
    if dst_look.shape[1] == 0:
        return np.zeros((n_pairs, 0))
    return set_means(dst_pair, dst_look, n_pairs)[1]


def blend(origin: np.ndarray, target: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(N, C) looks ``origin + w (target - origin)`` for blend fractions w (N,)."""
    return origin + w[:, None] * (target - origin)


def progress(r: np.ndarray, trip: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """(N,) share of the way done: (D - r) / (D - tol) clipped to [0, 1].

    Args:
        r: (N,) remaining distance to the destination set's centre.
        trip: (N,) D, the distance at the start of the particle's way.
        tol: (N,) the distance that counts as arrived.

    A trip within tol (nothing to travel) is done once r is within tol too.
    """
    long = trip > tol
    share = (trip - r) / np.where(long, trip - tol, 1.0)
    return np.where(long, np.clip(share, 0.0, 1.0), (r <= tol).astype(np.float64))


def trip_for(r: np.ndarray, w: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """(N,) the trip D at which ``progress(r, D, tol)`` equals w (a newborn's: it goes on
    from its parent's blend); r itself where r <= tol or w >= 1."""
    go = (r > tol) & (w < 1.0)
    return np.where(go, (r - w * tol) / np.where(go, 1.0 - w, 1.0), r)


def parent_looks(pair_of: np.ndarray, n_pairs: int, parent: np.ndarray, positions: np.ndarray,
                 new_positions: np.ndarray, *rows: np.ndarray) -> list[np.ndarray]:
    """Each newborn's parent values: the mean over its parent set's source particles.

    Args:
        pair_of: (N,) pair of each existing particle.
        n_pairs: number of pairs P.
        parent: (K,) parent set of each newborn.
        positions: (N, 3) existing particles; (K, 3) ``new_positions`` the newborns'.
        *rows: per-particle arrays (N, ...) to take the parents' values of.

    Returns:
        One (K, ...) array per ``rows``; a newborn whose parent set has no source
        particle takes its nearest existing particle's values.
    """
    parent = np.asarray(parent, dtype=np.int64)
    ok = (parent >= 0) & (parent < n_pairs)
    cnt = np.bincount(pair_of[pair_of >= 0], minlength=n_pairs)
    ok[ok] &= cnt[parent[ok]] > 0
    near = None
    if not ok.all() and positions.shape[0]:
        from scipy.spatial import cKDTree

        near = cKDTree(positions).query(new_positions[~ok])[1]
    out = []
    for v in rows:
        vals = np.zeros((parent.size,) + v.shape[1:], dtype=np.float64)
        if ok.any():
            vals[ok] = set_means(pair_of, v, n_pairs)[1][parent[ok]]
        if near is not None:
            vals[~ok] = v[near]
        out.append(vals)
    return out


# ---------------------------------------------------------------- morph state
class MorphLooks:
    """Blend state of a morphing system (row for row with ``Morph.system``).

    Attributes:
        colored: whether the looks start with three RGB columns.
        names: the blended attributes (those both systems have), in column order.
        dst_look: (Nd, C) the destination's looks.
        origin, target: (N, C) each particle's origin look and its last target look.
        w: (N,) blend fractions in [0, 1], never falling.
        trip: (N,) each particle's trip D (nan: measured at the next ``advance``).
    """

    def __init__(self, colored: bool, names: list[str], dst_look: np.ndarray,
                 origin: np.ndarray):
        self.colored = colored
        self.names = list(names)
        self.dst_look = dst_look
        self.origin = origin
        self.target = origin.copy()
        self.w = np.zeros(origin.shape[0])
        self.trip = np.full(origin.shape[0], np.nan)

    @classmethod
    def start(cls, source: ParticleSystem, destination: ParticleSystem) -> "MorphLooks | None":
        """The state for morphing ``source`` (the morphing copy: its colors are set to the
        origin looks) into ``destination``; None when neither has colors and they share
        no attribute (nothing to blend, nothing to pay)."""
        colored = source.colors is not None or destination.colors is not None
        names = sorted(set(source.attributes) & set(destination.attributes))
        if not colored and not names:
            return None
        state = cls(colored, names, look_matrix(destination, colored, names),
                    look_matrix(source, colored, names))
        state.paint(source)
        return state

    def _tol(self, morph) -> np.ndarray:
        return morph.params.tolerance_r * R11 * morph.system.sizes

    def _remaining(self, morph) -> np.ndarray:
        """(N,) distance from the shown centre of each particle's source set to its
        destination set's centre (nan: no pair)."""
        s = morph.system
        n_pairs = morph.n_pairs
        pair = morph.pair_of
        dst_c = morph.dst_center
        if dst_c.shape[0] != n_pairs:
            dst_c = set_means(morph.dst_pair, morph._dst.positions, n_pairs)[1]
        m, pivot, c = morph.macro.display_map(morph.macro_fraction,
                                              center=s.positions.mean(axis=0), drift=morph.arrival)
        return remaining_distances(np.ascontiguousarray(pair, dtype=np.int64),
                                   np.ascontiguousarray(s.positions, dtype=np.float64),
                                   np.ascontiguousarray(dst_c, dtype=np.float64), m, pivot, c)

    def _start_trips(self, r: np.ndarray, tol: np.ndarray) -> None:
        """Set the trips still unknown (the start's, or newborns') of the paired particles
        from their remaining distances r (N,) (nan: no pair) and tolerances (N,)."""
        got = np.isnan(self.trip) & np.isfinite(r)
        self.trip[got] = trip_for(r[got], self.w[got], tol[got])

    def measure(self, morph) -> None:
        """Measure the trips still unknown (the start's, or newborns') without blending."""
        if np.isnan(self.trip).any() and morph.system.n:
            self._start_trips(self._remaining(morph), self._tol(morph))

    def advance(self, morph) -> None:
        """After an iteration: each paired particle's target is its destination set's
        look and its blend fraction rises to its progress; the system's looks are
        repainted. Called by ``Morph`` after every iteration."""
        s = morph.system
        if self.w.shape[0] != s.n:
            raise ValidationError(f"morph looks out of step: {self.w.shape[0]} rows for "
                                  f"{s.n} particles (particles added or removed outside "
                                  "the morph)")
        if s.n == 0:
            return
        r = self._remaining(morph)
        tol = self._tol(morph)
        self._start_trips(r, tol)
        ok = np.isfinite(r)
        self.w[ok] = np.maximum(self.w[ok], progress(r[ok], self.trip[ok], tol[ok]))
        pair = morph.pair_of
        self.target[ok] = set_looks(morph.dst_pair, self.dst_look, morph.n_pairs)[pair[ok]]
        self.paint(s)

    def born(self, morph, parent: np.ndarray, new_positions: np.ndarray) -> None:
        """Newborns (the last K rows of ``morph.system``, ``morph.pair_of`` not yet
        grown) take their parent set's origin, target and blend fraction."""
        s = morph.system
        k = len(new_positions)
        n_old = s.n - k
        pair = morph.pair_of[:n_old]
        o, t, w = parent_looks(pair, morph.n_pairs, parent, s.positions[:n_old],
                               np.asarray(new_positions, dtype=np.float64),
                               self.origin, self.target, self.w)
        self.origin = np.concatenate([self.origin, o])
        self.target = np.concatenate([self.target, t])
        self.w = np.concatenate([self.w, w])
        self.trip = np.concatenate([self.trip, np.full(k, np.nan)])
        self.paint(s, rows=slice(n_old, None))

    def keep(self, keep: np.ndarray) -> None:
        """Drop the rows of removed particles (``keep``: (N,) bool)."""
        rows = np.flatnonzero(keep)
        self.origin = self.origin.take(rows, axis=0)
        self.target = self.target.take(rows, axis=0)
        self.w = self.w[rows]
        self.trip = self.trip[rows]

    def paint(self, system: ParticleSystem, done: bool = False, rows=slice(None)) -> None:
        """Write the blended looks into ``system`` (colors clipped to [0, 1]).

        Args:
            system: the morphing system or a frame copy of it (same rows).
            done: show the targets (w = 1): a converged morph's frame.
            rows: only these rows (the others are left as they are).
        """
        w = np.ones_like(self.w[rows]) if done else self.w[rows]
        look = blend(self.origin[rows], self.target[rows], w)
        c = 0
        if self.colored:
            if system.colors is None:
                system.colors = np.empty((system.n, 3))
            system.colors[rows] = np.clip(look[:, :3], 0.0, 1.0)
            c = 3
        for a in self.names:
            system.attributes[a][rows] = look[:, c]
            c += 1
