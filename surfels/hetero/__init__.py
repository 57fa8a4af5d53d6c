"""Heterogeneous particle generation: merge flat regions into larger particles (thesis §7.1).

One pass over the current particle list, in order:

- Every particle starts UNMARKED; a particle is considered only while still UNMARKED.
- For particle i, gather the UNMARKED particles within R = 1.5 x r(s_i, s_i) of it and
  the standard deviation of their normals. If it is at or above the threshold, or i has
  only itself as neighbour, i goes unchanged to the future list.
- Otherwise R grows by 1.25 while the deviation stays below the threshold; the last
  collection that satisfied it is marked SAME and replaced in the future list by one
  conglomerate particle with the mean normal.

Passes repeat on the future list until one changes nothing. The result keeps the
system's ``scale``.

Coverage is the invariant of the merge (issue 16). Every particle stands for a
*footprint*: the input particles it was made of (an input particle's footprint is its own
position). A collection is valid only if, besides the std-dev test, its conglomerate
disc covers the footprints of all its members:

- laterally: every footprint point within ``cover`` x rad of the disc's centre (the 3-D
  distance, so it stays true if the disc tilts);
- off the plane: every footprint point within ``flatness`` x r(1,1) of the plane, where
  r(1,1) is the natural spacing of the input's smallest particle, and the centre within
  it of the tangent plane of its nearest footprint point. This bounds the disc's
  sagitta over the surface it replaces, so the size follows the local curvature;
- sizes stay graded: the conglomerate is at most ``max_ratio`` times the size of every
  particle that would touch it (centre distance < 1.3 (rad_a + rad_b));
- a collection needs ``min_members`` (3) particles: two points fix no plane.

After each pass a particle left alone (all its neighbours taken) joins the touching
conglomerate nearest to it if the grown disc passes the same tests (``absorb``).
:class:`Rules` holds these switches; ``Rules.thesis()`` is §7.1 as written. The
compiled pass is ``surfels.hetero.kernels``; this module holds the rules and the API. The
README's "Sampling volumes and meshes" gives each default with its reason and the
figures on real data.

Choices where the thesis is silent (documented, named arguments):

- The deviation is sqrt(sum w |n_j - m|^2 / sum w) with m = sum w n_j / sum w and
  weights w = s_j^2 (disc areas; the thesis' plain mean for equal sizes): a large particle
  counts as the small ones it was made of (§5.3.2).
- The centre (``centre="surface"``) is on the surface: the footprint's area-weighted
  mean c, moved along the mean normal m to h0 of the least-squares fit
  h = h0 + kappa rho^2 of the footprint's heights h over the plane (c, m) against
  their squared lateral distance rho^2. On a curved surface the mean lies inside it (by
  about half the sagitta); ``centre="mean"`` keeps the members' weighted mean.
- The thesis gives the conglomerate the last valid search radius R. Taken literally
  (``radius="thesis"``) that overlaps: the next particle just outside the ball grows
  its own ball, whose disc covers half the first one, and settling pushes the crowded
  discs off the surface. By default (``radius="area"``) the radius is capped so the disc
  area equals the sum of the members' (sqrt(sum rad_j^2), §5.3.2: "the number of
  smaller particles which can cover a larger particle is equal to the area of the large
  particle divided by the area of the small particle"); for a full ball that is 0.95 R,
  which with ``cover`` = 1.16 still reaches the ball's rim. Either way the radius is
  never more than the collection's extent (max |p_j - c| + rad_j).
- Only UNMARKED particles take part in a collection (a particle is merged once per pass).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import ValidationError
from ..physics.simulation import settle
from ..system import R11, ParticleSystem, normalize_scale
from ..validate import hetero_threshold
from .kernels import _footprint_table, _pass

COVER = 1.16
"""A conglomerate's disc must reach every footprint point within this many radii."""
FLATNESS = 0.35
"""... and every footprint point must lie within this x r(1,1) of the disc's plane."""
MAX_RATIO = 3.0
"""Largest size ratio between a conglomerate and a particle touching it."""
TOUCH = 1.3
"""Two particles touch when their centres are closer than this x (rad_a + rad_b)."""
_RADIUS_MODES = {"thesis": 0, "area": 1, "touch": 2}


@dataclass(frozen=True)
class Rules:
    """How a collection may merge (module docstring); every field has a thesis value.

    Attributes:
        start: first search radius as a multiple of r(s_i, s_i) (thesis: 1.5).
        growth: factor the radius grows by while the region is flat (thesis: 1.25).
        max_size: cap on the size of a conglomerate (None: unbounded, the thesis).
        radius: ``"area"`` (default): the disc's area is the sum of its members'
            (§5.3.2); ``"touch"``: the gap to the nearest particle around (it rests
            touching it); ``"thesis"``: the last valid search radius (§7.1). All are
            capped by the search radius and the collection's extent.
        centre: ``"surface"`` (default) on the surface the footprint samples, ``"mean"``
            at the weighted mean (thesis).
        cover: every footprint point within cover x rad of the centre along the plane
            (``np.inf``: no test, the thesis).
        flatness: ... and within flatness x r(1,1) of the plane, and the centre within it
            of the tangent plane of its nearest footprint point (``np.inf``: no test).
        max_ratio: largest size ratio between a conglomerate and a touching particle
            (None: no grading, the thesis).
        overlap: with ``radius="touch"``, how far (in the neighbour's radii) the disc may
            reach into its nearest neighbour.
        min_members: fewest particles a collection needs (thesis: 2, any neighbour; two
            points do not fix a plane, and their midpoint disc overlaps the particles
            beside them).
        absorb: after each pass, a particle left alone (every neighbour taken) joins the
            touching conglomerate nearest to it if the grown one passes every test
            (False: the thesis, it stays alone for good).
    """

    start: float = 1.5
    growth: float = 1.25
    max_size: float | None = None
    radius: str = "area"
    centre: str = "surface"
    cover: float = COVER
    flatness: float = FLATNESS
    max_ratio: float | None = MAX_RATIO
    overlap: float = 0.0
    min_members: int = 3
    absorb: bool = True

    def __post_init__(self):
        for name, lo in (("start", 0.0), ("growth", 1.0)):
            v = getattr(self, name)
            if not _is_number(v) or not np.isfinite(v) or v <= lo:
                raise ValidationError(f"heterogenize: {name} must be a finite number > {lo:g}, "
                                      f"got {v!r}")
        for name in ("cover", "flatness"):
            v = getattr(self, name)
            if not _is_number(v) or np.isnan(v) or v <= 0:
                raise ValidationError(f"heterogenize: {name} must be a number > 0 (inf: no "
                                      f"test), got {v!r}")
        if self.max_size is not None and (not _is_number(self.max_size)
                                          or not np.isfinite(self.max_size)
                                          or self.max_size <= 0):
            raise ValidationError(f"heterogenize: max_size must be > 0 or None, "
                                  f"got {self.max_size!r}")
        if self.max_ratio is not None and (not _is_number(self.max_ratio)
                                           or not np.isfinite(self.max_ratio)
                                           or self.max_ratio < 1):
            raise ValidationError(f"heterogenize: max_ratio must be >= 1 or None, "
                                  f"got {self.max_ratio!r}")
        if not _is_number(self.overlap) or not 0 <= self.overlap <= 1:
            raise ValidationError(f"heterogenize: overlap must be in [0, 1], got {self.overlap!r}")
        if isinstance(self.min_members, bool) or not isinstance(self.min_members, (int, np.integer)) \
                or self.min_members < 2:
            raise ValidationError(f"heterogenize: min_members must be an integer >= 2, "
                                  f"got {self.min_members!r}")
        if self.radius not in _RADIUS_MODES:
            raise ValidationError(f"heterogenize: radius must be one of "
                                  f"{', '.join(_RADIUS_MODES)}, got {self.radius!r}")
        if self.centre not in ("surface", "mean"):
            raise ValidationError(f"heterogenize: centre must be 'surface' or 'mean', "
                                  f"got {self.centre!r}")

    @classmethod
    def thesis(cls) -> "Rules":
        """§7.1 as written: no coverage, flatness or grading test, the search radius, the mean."""
        return cls(radius="thesis", centre="mean", cover=np.inf, flatness=np.inf,
                   max_ratio=None, min_members=2, absorb=False)


@dataclass(frozen=True)
class Footprint:
    """The input particles each current particle stands for (model units of the input).

    Attributes:
        points: (M, 3) positions. normals: (M, 3) unit normals. weights: (M,) areas (s^2).
        owner: (M,) int64 index of the current particle each point belongs to.
        unit: r(1,1) of the smallest input particle (the flatness unit).
    """

    points: np.ndarray
    normals: np.ndarray
    weights: np.ndarray
    owner: np.ndarray
    unit: float

    @classmethod
    def of(cls, system: ParticleSystem) -> "Footprint":
        """Each particle of ``system`` is its own footprint."""
        return cls(system.positions.copy(), system.normals.copy(), system.sizes ** 2,
                   np.arange(system.n, dtype=np.int64),
                   R11 * float(system.sizes.min()) if system.n else R11)

    def regrouped(self, group: np.ndarray) -> "Footprint":
        """The footprint after a pass that sent particle i to ``group[i]``."""
        return Footprint(self.points, self.normals, self.weights, group[self.owner], self.unit)


def _is_number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float, np.number))


def heterogenize_pass(system: ParticleSystem, threshold: float, rules: Rules | None = None,
                      footprint: Footprint | None = None
                      ) -> tuple[ParticleSystem, np.ndarray]:
    """One pass of §7.1 with the coverage invariant (see the module docstring).

    Args:
        system: any ParticleSystem (not edited).
        threshold: allowed standard deviation of the normals (the thesis used 0.1-0.25).
        rules: the merge rules (None: ``Rules()``).
        footprint: what each particle of ``system`` stands for (None: itself).

    Returns:
        (the future system, group (N,) int64: index of the future particle that each
        input particle became or joined).
    """
    threshold = hetero_threshold(threshold)
    rules = Rules() if rules is None else rules
    if system.n == 0:
        return system.copy(), np.zeros(0, dtype=np.int64)
    fp = Footprint.of(system) if footprint is None else footprint
    if len(fp.owner) and (fp.owner.min() < 0 or fp.owner.max() >= system.n):
        raise ValidationError("heterogenize: footprint owners must index the system's particles")
    fstart, forder = _footprint_table(fp.owner, system.n)
    tol = rules.flatness * fp.unit if np.isfinite(rules.flatness) else np.inf
    span = system.positions.max(axis=0) - system.positions.min(axis=0)
    diameter = float(np.linalg.norm(span)) + float(system.radii.max()) * 2.0
    cfg = (R11, float(rules.max_size or 0.0), _RADIUS_MODES[rules.radius],
           rules.centre == "surface", float(rules.cover), float(tol),
           float(rules.max_ratio or 0.0), TOUCH, float(rules.overlap))
    group, p, n, s, merged = _pass(
        system.positions, system.normals, system.sizes,
        np.ascontiguousarray(fp.points, dtype=np.float64),
        np.ascontiguousarray(fp.normals, dtype=np.float64),
        np.ascontiguousarray(fp.weights, dtype=np.float64), fstart, forder, threshold,
        float(rules.start), float(rules.growth), diameter, cfg, int(rules.min_members),
        bool(rules.absorb))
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
                         oriented=ori, selected=sel, scale=system.scale,
                         **merged_looks(system, group, len(s),
                                        np.bincount(fp.owner, weights=fp.weights,
                                                    minlength=system.n)))
    return out, group


def merged_looks(system: ParticleSystem, group: np.ndarray, n_out: int,
                 weights: np.ndarray) -> dict:
    """Colors and attributes of merged particles: the ``weights``-weighted mean of their
    members' (the members' areas: a conglomerate's look is its footprint's area-weighted
    mean colour, and a label becomes the mean label, a fraction between labels).

    Args:
        system: the input particles (N).
        group: (N,) int64 output particle of each input particle.
        n_out: number of output particles.
        weights: (N,) >= 0 area each input particle stands for.

    Returns:
        ``colors`` and ``attributes`` keyword arguments of ``ParticleSystem`` (N_out rows).
    """
    if not system.has_looks:
        return {}
    total = np.bincount(group, weights=weights, minlength=n_out)
    total = np.where(total > 0, total, 1.0)

    def mean(v):
        return np.bincount(group, weights=weights * v, minlength=n_out) / total

    out = {"attributes": {k: mean(v) for k, v in system.attributes.items()}}
    if system.colors is not None:
        out["colors"] = np.clip(np.stack([mean(c) for c in system.colors.T], axis=1), 0.0, 1.0)
    return out


def heterogenize_groups(system: ParticleSystem, threshold: float, *, max_passes: int = 100,
                        progress: Callable[[str, int, int], None] | None = None,
                        **rules) -> tuple[ParticleSystem, np.ndarray]:
    """:func:`heterogenize`, also returning owner (N,) int64: the output particle each
    input particle ended in (so input particle i lies on output disc owner[i])."""
    if not isinstance(system, ParticleSystem):
        raise ValidationError(f"heterogenize needs a ParticleSystem, got {type(system).__name__}")
    if isinstance(max_passes, bool) or int(max_passes) != max_passes or max_passes < 1:
        raise ValidationError(f"max_passes must be an integer >= 1, got {max_passes!r}")
    threshold = hetero_threshold(threshold)
    rules = Rules(**rules)
    fp = Footprint.of(system)
    if system.n == 0:
        return system.copy(), fp.owner
    cur = system
    for k in range(int(max_passes)):
        nxt, group = heterogenize_pass(cur, threshold, rules, fp)
        fp = fp.regrouped(group)
        if progress is not None:
            progress("heterogeneous pass", k + 1, int(max_passes))
        changed = nxt.n != cur.n
        cur = nxt
        if not changed:
            break
    return (cur if cur is not system else system.copy()), fp.owner


def heterogenize(system: ParticleSystem, threshold: float, *, max_passes: int = 100,
                 progress: Callable[[str, int, int], None] | None = None,
                 **rules) -> ParticleSystem:
    """Merge flat regions into larger particles until a pass changes nothing (§7.1).

    Works on any ParticleSystem (homogeneous or not); the input is not edited. Every
    conglomerate covers the input particles it replaces (module docstring).

    Args:
        system: the particles.
        threshold: allowed standard deviation of the normals in a merged region,
            sqrt(1 - |mean normal|^2) in [0, 1) (thesis: 0.1, 0.15, 0.25).
        max_passes: stop after this many passes even if the last one changed something.
        progress: progress(stage, done, total) called after each pass.
        **rules: the fields of :class:`Rules` (start, growth, max_size, radius, centre,
            cover, flatness, max_ratio, overlap); ``**dataclasses.asdict(Rules.thesis())`` is §7.1
            as written.

    Returns:
        A new ParticleSystem with the same ``scale``.
    """
    return heterogenize_groups(system, threshold, max_passes=max_passes, progress=progress,
                               **rules)[0]


def heterogeneous_stage(system: ParticleSystem, threshold: float, iterations: int, *,
                        params=None, progress: Callable[[str, int, int], None] | None = None,
                        constraint: Callable | None = None, keep_coverage: bool = True,
                        **rules) -> ParticleSystem:
    """The heterogeneous half of sampling (§7.0 step 4, §7.1): merge, then settle.

    ``system`` (the settled homogeneous particles) is merged by :func:`heterogenize`,
    rescaled so the smallest size is 1 and settled ``iterations`` steps. With
    ``keep_coverage`` the settling runs under a
    :class:`~surfels.coverage.CoverageConstraint`: every disc stays where it covers the
    input particles it stands for, so settling opens no gap (issue 16); the physics
    moves the particles within that slack.

    Args:
        system: the homogeneous particles (not edited).
        threshold: the normal std-dev threshold of §7.1.
        iterations: settling steps after the merge.
        params: physics constants.
        progress: progress(stage, done, total).
        constraint: a surface hook (iso-surface or mesh) run before the coverage hook.
        keep_coverage: hold the coverage while settling (False: free, the thesis).
        **rules: :class:`Rules` fields.

    Returns:
        The heterogeneous ParticleSystem (smallest size 1).
    """
    from ..coverage import CoverageConstraint

    het, owner = heterogenize_groups(system, threshold, progress=progress, **rules)
    normalize_scale(het)
    hooks = [] if constraint is None else [constraint]
    keep = None
    if keep_coverage and iterations and het.n:
        keep = CoverageConstraint(het, system.positions * system.scale, owner,
                                  R11 * float(system.sizes.min()) * float(system.scale),
                                  normals=system.normals)
        hooks.append(keep)
    settle(het, iterations, params, progress, stage="settle (hetero)", constraint=hooks)
    if keep is not None:
        keep.apply(het)            # the hooks ran before each step: undo the last one's excess
    return het


def touching_size_ratio(system: ParticleSystem, touch: float = TOUCH) -> float:
    """Largest size ratio between two touching particles (centres closer than
    touch x (rad_a + rad_b)); 1 for fewer than two particles or no touching pair."""
    from ..physics.neighbors import neighbor_pairs

    if system.n < 2:
        return 1.0
    pairs = neighbor_pairs(system.positions, system.sizes, touch)   # d < touch r(s_a, s_b)
    if len(pairs) == 0:
        return 1.0
    a, b = system.sizes[pairs[:, 0]], system.sizes[pairs[:, 1]]
    return float(np.max(np.maximum(a, b) / np.minimum(a, b)))
