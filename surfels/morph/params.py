"""MorphParams: every constant of the morph (thesis §4.1-4.3) with the thesis' value."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from ..errors import ValidationError

MACRO_MODES = ("eigen", "rigid", "none")
CORRESPONDENCE_MODES = ("auto", "wedge", "nearest", "spherical")


@dataclass(frozen=True)
class MorphParams:
    """Constants of the morph; defaults are the thesis' values where it gives one.

    Distances named ``*_rad`` are multiples of a particle's radius rad = r(1,1) s / 2;
    distances named ``*_r`` are multiples of the natural spacing r(s, s) = r(1,1) s.
    """

    epsilon: float = 0.03
    """eps of §4.2.4 step (4), EQ 2-4: the fraction of the remaining center / normal /
    sweep-line difference a correspondence pair moves per iteration (overdamped limit)."""
    growing_ratio: float = 2.0
    """Beyond the thesis (its figure 9: a sphere into a head): a *growing* morph, whose
    destination's area (the sum of its sizes squared: its particle count for equal sizes)
    is more than growing_ratio x the source's, starts at eps = min(epsilon,
    growing_epsilon) and goes on at epsilon (or the schedule's eps, if higher) once the
    system's area is more than 1 / growing_ratio of the destination's.
    Its sheet's area must grow by that ratio, and every new particle is born at an event
    pass beside particles already in the sheet (§4.2.5, balance, stretching): at the
    thesis' 0.03 the sheet stretches faster than births fill it, and the newborns at its
    tears leave as strays (sphere -> scanned bunny, 2,814 -> 8,433: about 400 removed by
    iteration 100, then the stray pause held 2.5 % loose particles and the count at 47 %
    for 500 iterations). 0 turns it off."""
    growing_epsilon: float = 0.01
    """See growing_ratio. Sphere -> bunny: worst frame 0.5 % loose (was 2.5 %), converged at
    1,950 (was 1,750); sphere -> MNI brain (1,481 -> 8,941): 1.6 % loose, 33 pieces (was
    39), converged at 2,200 (was not within 3,000). A constant 0.01 converged at 2,300 and
    2,600; 0.005 left the brain 0.53 r(1,1) off after 2,000 iterations."""
    shrinking_ratio: float = 2.0
    """Beyond the thesis: a *shrinking morph*, whose source's area (the sum of its sizes
    squared) is more than shrinking_ratio x the destination's, fuses its walls (fuse_r),
    and when its correspondence pulls the sheet apart (more than tear_slowdown of its
    paired neighbour pairs would step apart by more than 0.1 r(1,1), each particle
    epsilon of the way to its set's destination center under the force's cap: neighbouring
    places in different directions, ``pace.first_step_tearing``) it
    starts at eps = shrinking_epsilon and goes on at epsilon (or the schedule's eps, if
    higher) once the system's area is within shrinking_until x the destination's. At
    the thesis' pace such a sheet sheds its surplus by tearing, faster than its walls
    fuse: scanned bunny -> sphere (8,433 -> 2,814; 2.8 % of its pairs) fell to 2,092
    particles by iteration 275 and its worst frame had 5.4 % loose particles and 3
    pieces; started at 0.01: 0.3 % and 1, converged at 2,200 iterations (was 2,600).
    Spheres shrinking into spheres (each set straight in: 0-0.6 % of the pairs) and the
    MNI brain -> sphere (0.7 %) keep the thesis' pace: started at 0.01, a sphere of
    radius 21 into one of 10 took 1,850 iterations instead of 1,250 and came apart in 2
    pieces. 0 turns it off (>= 1 otherwise)."""
    shrinking_epsilon: float = 0.01
    """See shrinking_ratio."""
    shrinking_until: float = 1.1
    """See shrinking_ratio (>= 1)."""
    tear_slowdown: float = 0.01
    """Beyond the thesis: while the macro runs, a system whose share of loose particles
    (fewer than stray_neighbors within stray_r) exceeds the destination's own by more
    than this (and by more than 10 particles: on a 200-particle torus a two-particle neck
    is 1 %) drops to eps = growing_epsilon (the schedule may raise it again later), so
    a tearing sheet is pulled on slowly while births and the physics close it. Not in a
    heterogeneous morph, whose growing and shrinking sizes make the loose test fire on
    frames that are not torn (sphere -> §7.1-merged bunny, 979 -> 1,113: 21 % of its worst
    frame "loose" with and without the slowdown, which only delayed its convergence from
    1,750 to 2,800 iterations).
    anatomical.nii -> bunny (its slab in 30 pieces): worst frame 1.8 % loose (4.7 %
    without), 31 pieces (22; the source's own 30), converged at 2,800 (2,300). No other
    row of the README's tables tears that far: their trajectories are unchanged. 0 turns
    it off."""
    tear_window: int = 10
    """Beyond the thesis: in a morph on the spherical map (two folded sheets,
    ``spherical.py``) the torn-sheet test of tear_slowdown also counts the particles of
    the sheet (born tear_window or more iterations ago) removed as strays over the last
    tear_window iterations. Stray removal takes torn particles every iteration, so the
    loose share alone stays low while such a sheet tears: anatomical.nii, closed ->
    bunny (11,646 -> 8,433) lost 4,263 particles as strays in its first 100 iterations
    at 0.3 % loose, then its worst frame was 1.7 % loose and 8 pieces (with the strays
    counted 0.8 % and 5; README "Real shapes"). Elsewhere strays are how a neck's or a
    shrinking sheet's surplus leaves: counted in the primitive morphs they slowed every
    one by 40-55 % of its iterations with no figure gained. 0 counts only the loose."""
    wedges: int = 6
    """Wedges of a partition (§4.2.1, figure 3: "we used 6")."""
    neighbor_r: float = 1.4
    """Neighbors of a set for partitions: within neighbor_r x r(s_a, s_b) (the first ring
    of a settled sheet; §4.2.2 says "neighbors" without a radius)."""
    correspondence: str = "auto"
    """How pairs are formed: 'wedge' grows seed pairs by wedge partitions (§4.2.1-4.2.3),
    'nearest' gives every destination particle to its nearest source particle
    (``correspond.nearest_correspond``; from the source's moment-matched positions where
    the two systems' proportions differ, ``correspond.moment_matched`` and
    ``MOMENT_ANISOTROPY``), 'spherical' does so between the two sheets'
    spherical images (``spherical.spherical_correspond``: each sheet smoothed until its
    folds are gone and projected on the unit sphere, so neighbours keep neighbouring
    targets however differently the two shapes fold). 'auto' takes the spherical map
    between two folded sheets (spherical_folded), each one piece whose image covers
    spherical_coverage of the sphere, else the wedge correspondence unless it leaves more
    than auto_unmatched of the destination unmatched (a sparser or very differently
    shaped source: a real shape), then the nearest one; the nearest one at once where
    either system's sizes vary (``spherical.uneven_sizes``: the wedge growth matches
    counts, not areas)."""
    auto_unmatched: float = 0.25
    """See correspondence."""
    spherical_coverage: float = 0.75
    """The least share of the unit sphere each spherical image must cover
    (``spherical.coverage``) for the spherical map: a torus's image covers 0.41 (its
    ring), two spheres' 0.18 (two spots), the real sheets of the README's "Real shapes"
    0.82 (anatomical.nii closed) to 1.0."""
    spherical_folded: float = 0.02
    """'auto' takes the spherical map only between two sheets each with more than this
    share of its normals facing its centroid (``spherical.folded_share``: a sphere, a
    cube, an ellipsoid 0, the scanned bunny 0.11, the MNI brain 0.17, a torus 0.32, whose
    image does not cover the sphere). Where one side is star-shaped the maps of §4.2
    keep the sheet and the final figures closer (MNI brain -> sphere through the
    images: 2,500 iterations, mean 0.030, max 0.11, loose 0.7 %; by the wedge map 2,700,
    0.020, 0.07, 0.2 %; sphere -> MNI brain 38 pieces at worst, 33 by the nearest map)."""
    macro: str = "eigen"
    """Macro alignment (§4.1): 'eigen' (§4.1.2), 'rigid' (§4.1.1) or 'none'."""
    micro: bool = True
    """Run the micro morph (§4.2); False moves the source rigidly only (MOPS_MACRO)."""
    macro_frames: int = 600
    """Iterations over which the macro transform is applied incrementally (§4.1.1, §4.0):
    frame i shows the object carried min(1, i / macro_frames) of the way, its centroid on
    the straight line (``MacroTransform.display`` with the micro state's centroid), so a
    frame written every k iterations moves it k / macro_frames of the distance (10 % at
    k = 50). The morph does not converge before it."""
    birth: bool = True
    """Grow particles during the morph (§4.2.5; script INTERPOLATION GROW)."""
    birth_search_rad: float = 2.2
    """S = particles within 2.2 x rad of the placement point P (§4.2.5)."""
    birth_sigma_max: float = 0.7
    """Refuse a birth where the normals' deviation sigma (EQ 5) exceeds 0.7 (§4.2.5 fn. 1)."""
    birth_parent_r: float = 1.0
    """Beyond the thesis: a set grows only once it is within birth_parent_r x r(1,1) of its
    place (residual |dc|), so a newborn, whose target lies one spacing beyond its parent's,
    does not run ahead of the surface and tear off; 0 turns the gate off."""
    birth_link_r: float = 1.2
    """Beyond the thesis: when the mean of S lies farther than birth_link_r x the natural
    spacing from every particle of the parent set (a wide tear), the newborn takes P."""
    birth_min_links: int = 2
    """Beyond the thesis: a newborn needs this many source particles within 1.5 natural
    spacings, so it is born into the sheet, not beside it."""
    birth_clearance_r: float = 0.7
    """Refuse a birth within birth_clearance_r x r(1,1) s of a particle ("the surrounding
    space of the source wedge i is sufficiently empty", §4.2.5)."""
    death_beta: float = 0.4
    """Death: an orphaned or unmatched particle with death_count or more particles within
    death_beta x rad is removed (§4.2.6: beta = 0.4)."""
    death_count: int = 3
    """How many close particles make a particle "tightly surrounded" (§4.2.6: three)."""
    fuse_r: float = 1.3
    """Beyond the thesis (§4.2.6 for two sheets that meet): in a *shrinking morph* (the
    source's area, the sum of its sizes squared, is more than shrinking_ratio x the
    destination's: its folds close as its area shrinks), while the system holds more particles than the destination and has not
    nearly arrived, of two particles within fuse_r x r(s_a, s_b) whose normals point
    opposite ways (n_a . n_b < -0.5: the walls of a closing fold, face to face) the one
    facing its nearest destination particle's normal less leaves when its set holds more
    source than destination particles, unless that destination particle has such a facing
    neighbour itself (the destination's own folds); at most fuse_max_fraction of the
    particles per event pass and never more from a set than its surplus (these last
    three counted in particles). 0 turns it off."""
    fuse_max_fraction: float = 0.02
    """See fuse_r."""
    stray_r: float = 1.5
    """Beyond the thesis (§4.2.6's "squeezed out"): a particle with fewer than
    stray_neighbors neighbors within stray_r x r(s_a, s_b) has left the surface and is
    removed (checked every iteration; when the destination itself has such particles,
    e.g. sheet corners, only particles with no neighbor at all), as is every piece of
    fewer than stray_component particles (checked with births and deaths) unless the
    destination has pieces that small. Their destination particles become unmatched
    and are grown back at the edge of the surface. 0 turns it off."""
    stray_neighbors: int = 3
    """See stray_r."""
    stray_dst_loose: float = 0.1
    """The sparse-particle test of stray_r applies when at most this share of the
    destination's own particles has fewer than stray_neighbors neighbors (a real
    surface has a few such particles and some specks; an open sheet's rim many), and a
    particle headed for one of those keeps its own exemption. 10 %: scans and masks the
    project had not tuned on are 3-5 % loose (pymeshlab's face range scan 4.8 %, its
    chameleon point set 4.0 %, a voxelized airplane 3.2 %); at 2 % their morphs from a
    sphere kept every torn particle, 11.0 / 7.4 / 7.8 % of a frame loose at worst, and
    now 4.4 / 4.8 / 3.7 %, each within its destination's own + 1 %, converged 550, 1,250
    and 300 iterations sooner. See stray_dst_loose_merged."""
    stray_dst_loose_merged: float = 0.02
    """stray_dst_loose for a destination of several sizes (a §7.1 merge, whose large discs
    stand apart by design): a merged oblique anatomical.nii (4.6 % loose) lost coverage
    at 10 % (not converged in 3,000, hole 1.34 r(1,1)); at 2 % it converges at 2,700."""
    stray_component: int = 4
    """See stray_r."""
    stray_piece: float = 0.05
    """A piece smaller than stray_piece x the destination's smallest piece (a droplet
    left between two snaps of a neck) is removed too (with stray_component as floor)."""
    stray_max_fraction: float = 0.02
    """At most this fraction of the particles (at least one) leaves as strays per
    iteration, so a turbulent morph thins out slowly instead of dissolving. 2 %: a
    growing morph (small sphere -> bigger torus, §4.2.5) withdraws up to ~15 failed
    newborns per birth pass of ~700 particles; a 0.5 % cap left them standing as cloud
    particles for several iterations (4 % of its sampled frames >= 1 % sparse)."""
    stray_budget: float = 0.1
    """Removal of sparse particles pauses while the strays removed and not yet grown back
    exceed this fraction of the particles, so a small or tightly curved system never
    dissolves; detached specks (pieces under stray_component / stray_piece) still go.
    10 %: torus -> sphere squeezes ~5 % of the torus out by iteration 75 (its inner
    ring); at 5 % removal paused there and the loose particles stood as specks and
    sparse particles (component count 1, 5, 2, 1 over iterations 70-150). A system with
    more than (1 + stray_budget) x the destination's particles has particles to spare
    and never pauses, and the strays it removes while above that count are not owed: MNI
    brain (8.9k) -> sphere (1.5k) paused from the start and its loose share rose to 6 %
    of its frames' particles as it shrank; a sphere shrinking to a fifth of its area,
    its debt run up while it shed its surplus, paused once near the count and kept 3.2 %
    loose particles for 100 iterations. While paused, a sparse orphan (§4.2.3) of a set
    with more source particles than destination particles still goes, up to the set's
    surplus, and is not owed (``Morph._spare_orphans``): fusing sheets squeeze such
    particles out (anatomical.nii -> bunny, its 30 pieces pulled into one: worst frame
    10.8 % loose and 32 pieces before, 4.7 % and 22 after; it converges at 2,300, was 2,450)."""
    stray_grace: int = 1
    """Iterations a newborn may have fewer than stray_neighbors neighbors (not none).
    1: a birth (§4.2.5 or balance) that did not land in the sheet after its first
    physics step is withdrawn (its destination particle is grown again later) instead
    of standing beside the sheet as a cloud particle; 5 let ~30 % of the balance
    births of a growing morph count as sparse for 5 iterations each."""
    balance: bool = True
    """Beyond the thesis: once a pair has arrived (residual < arrive_r), its source set is
    brought to the size of its destination set, one particle per check: a set with more
    source particles loses one (an orphan first, else the most crowded), a set with more
    destination particles grows one at its farthest destination member's place. So the
    final count matches the destination's (the thesis' sets keep their counts, §4.3)."""
    stacked_r: float = 0.75
    """Beyond the thesis: when the mean residual is under twice the tolerance, a particle
    farther than stacked_r x r(1,1) s from its target while another particle sits within
    half a spacing of that target (it lies on top of the surface) is removed."""
    refine: bool = True
    """Beyond the thesis: an arrived set of several source and destination particles is
    split into one-to-one pairs (nearest assignment), so each particle, not only the
    set's center, reaches the destination."""
    arrive_r: float = 0.5
    """A pair has arrived when its residual |dc| < arrive_r x r(1,1)."""
    repair_r: float = 3.0
    """Beyond the thesis (§4.3's force deadlock, among pairs): once eps stands at eps_max,
    the macro is done, the count is within settle_count of the destination's and every
    destination particle has a pair, every repair_every iterations the source particles of
    one-to-one pairs still more than arrive_r from their destination particle, with the
    one-to-one particles within repair_r x r(1,1) s of them, trade destination particles
    so that the sum of squared distances is least (a sparse optimal assignment, each
    keeping its own place as a choice). Such a particle sits on the surface beside its
    place while a neighbour holds it, and neither moves: sphere -> pymeshlab's bone (3,364
    particles) stood at mean residual 0.167 r(1,1), 97 pairs 1-3 r off (its 98th
    percentile 1.07, over tolerance_max_r) for 1,000 iterations. (Run while the fill still
    grew the sheet, it sent particles across its gaps: sphere -> MNI brain on two threads
    42 pieces at worst against 37.) 0 turns it off."""
    repair_every: int = 50
    """See repair_r."""
    adopt_after: int = 100
    """Beyond the thesis: a destination particle unmatched for this many iterations (so
    §4.2.5 births had their chance), next to an arrived pair, joins that pair's
    destination set (balance then grows its source particle), so no hole stays; 0 turns
    it off."""
    fill_r: float = 0.6
    """Beyond the thesis (after §4.2.5): once the mean residual is under twice the
    tolerance, a destination particle with no source particle within fill_r x r(1,1) s
    for fill_after iterations is a vacancy the sheet closed around (on a settled morph
    the nearest particle of a destination particle is ~0.05 r(1,1) away; at a vacancy
    0.7-0.9, its neighbors compressed around it, each stuck short of its own target): a
    particle is born at its place. The morph converges only when every destination
    particle is covered; with fill on, that replaces the test that the sets lack at
    most 0.5 % of the destination's count in source particles (a short set whose
    places other sets' particles hold is bookkeeping, not a hole). 0 turns it off."""
    fill_after: int = 50
    """See fill_r."""
    fill_front_after: int = 100
    """Once the macro is done, a destination place uncovered (fill_r) for fill_front_after
    iterations next to a destination neighbor covered for as long, with stray_neighbors
    source particles within stray_r of it, is one the sheet does not reach by bending (a
    fold tighter than the sheet bends: the walls of a brain's sulcus face each other
    closer than 1.5 r(1,1)); it gets a particle, so the sheet grows into the fold ring by
    ring instead of all at once late. Then a particle standing on its own place with two
    neighbors is no stray (0: off)."""
    fill_front_max_fraction: float = 0.02
    """At most this fraction of the particles (at least one) is born per event by the front
    fill, and by the fill that runs once eps is at eps_max before the morph has nearly
    arrived; the places nearest the sheet first (so the count, and the centroid, do not
    jump in one frame)."""
    stretch_lower: float = 1.6
    """Beyond the thesis (§5.6.2's stretching, applied to the morph): while the source
    sheet spreads over a larger destination, two neighbors farther apart than
    stretch_lower x r(s_a, s_b) (and closer than stretch_upper) whose normals agree get a
    particle at their midpoint, in the set of whichever of the two lacks more source
    particles against its destination set (none if neither lacks any), so the sheet
    keeps its density and holds together instead of tearing (at 1.5 r the loose test of
    the acceptance, 3 neighbors within 1.5 r, starts failing). 0 turns it off."""
    stretch_upper: float = 2.6
    """See stretch_lower (a wider opening is a tear, for the births of §4.2.5)."""
    stretch_clearance_r: float = 0.78
    """A stretch birth is refused within stretch_clearance_r x r(s_a, s_b) of a particle."""
    stretch_max_fraction: float = 0.5
    """At most this fraction of the particles is born by stretching per event check."""
    balance_clearance_r: float = 0.35
    """A balance birth is refused within balance_clearance_r x r(1,1) s of a particle."""
    cover_hold: int = 60
    """Beyond the thesis (issue 16: a heterogeneous destination keeps its coverage): once
    a heterogeneous morph (sizes differ between or within the two systems) meets the
    convergence test below, each particle in a one-to-one pair is held on its destination
    disc, the way ``surfels.coverage.CoverageConstraint`` holds a merged disc on its
    footprint while it settles: its centre within a reach of the destination particle's,
    its normal within a tilt of its normal, its size within a gap of its size; reach,
    tilt and gap shrink linearly over cover_hold iterations from the largest offsets at
    the start to cover_hold_rad / cover_hold_deg / 0, and only then does the morph
    converge. The destination was settled into a covering arrangement that the mixed-size
    physics pulls the discs off: sphere -> the merged bunny (979 -> 1,113 particles, the
    bunny's 2,952 merged)
    converged with mean residual 0.037 r(1,1) and covered 98.4 % of the homogeneous
    surface (98.3 % after 400 more iterations; 99.97 % with the final normals put at the
    destination's positions); held, 99.93 %. Under the hold every set counts as
    arrived, so balance and refine make every pair one-to-one. Homogeneous morphs are
    not held (their figures and trajectories are those before it). 0 turns it off."""
    cover_hold_rad: float = 0.005
    """See cover_hold: the centre's reach left at the end, in radii of the destination
    particle. The merged destination covers its surface with little slack (its discs
    were settled against the coverage bound): the merged bunny at 0.35 scale, its discs
    moved at random by 0.005 / 0.01 / 0.02 / 0.05 of their radii, covers 100 / 99.97 /
    99.86 / 99.49 % of the homogeneous surface, and the physics presses a held disc
    against its slack, not at random: sphere -> that bunny ended at 99.66 % covered with
    0.02 and 1 degree, 99.93 % with 0.005 and 0.25 degrees."""
    cover_hold_deg: float = 0.25
    """See cover_hold: the normal's tilt left at the end, degrees."""
    event_every: int = 5
    """Births and deaths are checked every this many iterations."""
    size_rate: float = 0.03
    """Fraction of the size difference to the destination set closed per iteration
    (heterogeneous morphs, thesis §10)."""
    size_room: bool = True
    """Beyond the thesis (issue 16: coverage in every frame): until its set has arrived
    (residual under arrive_r), a size moves towards its destination set's only as far as
    the room its neighbours leave (``micro.room_sizes``: the size that would just touch
    its 6 nearest particles at the natural spacing), so a disc grows only as the sheet
    spreads and shrinks only as it closes in. At size_rate alone the sizes ran ahead of
    the sheet: sphere -> the merged bunny (979 -> 1,113 particles, sizes 1-3.16) pushed
    its grown discs off the sheet, its worst frame 18 % loose and its lowest sheet
    closure (``metrics.sheet_closure``) 0.44, against the destination's 0.92 (the
    homogeneous bunny morph: 0.3 % loose, closure 0.87). False: size_rate alone."""
    max_step_r: float = 0.25
    """Cap of the morph force: it alone moves a particle at most max_step_r x r(1,1) s per
    iteration (the acceptance bound is one r(1,1))."""
    schedule_after: int = 100
    """The eps schedule starts judging progress after this many iterations."""
    eps_growth: float = 1.5
    """eps schedule (beyond §4.3): eps *= eps_growth when progress stalls."""
    eps_max: float = 0.3
    """Largest eps the schedule reaches while the shape is still on its way."""
    eps_final: float = 2.0
    """Largest eps once the shape has arrived (mean residual under final_r, or stalled at
    eps_max under twice final_r: sphere -> the closed anatomical.nii at 0.3 scale, 4,060
    particles folded tighter than the sheet bends, stood at 0.303 r(1,1) at eps_max and
    never converged; going on it settles at 2,900 iterations): what then holds particles
    off their places is the uneasy equilibrium of §4.3 between the morph
    forces and the sheet's own, typically a destination whose particles are not at rest
    spacing (a volume or mesh sample settled a few steps); the thesis breaks it by raising
    eps. The residual left is the sheet's force over eps times the gain: on a sphere ->
    MNI brain morph (8.9k) it stood at 0.096 r(1,1) at eps 1 and 0.072 at 2 (tolerance
    0.08). The morph force is a damped spring (stiffness gain x eps on a particle of mass
    3 pi s^2 / 4): stable up to eps of about 90 at dt 0.05, so 2 keeps a wide margin.
    (An eps_max above it wins.)"""
    final_r: float = 0.3
    """See eps_final (x r(1,1))."""
    stall_window: int = 60
    """Iterations over which progress is judged."""
    stall_ratio: float = 0.97
    """Progress stalls when the residual fell to more than stall_ratio of its value one
    window ago."""
    tolerance_r: float = 0.08
    """Converged when the mean pair residual |dc| < tolerance_r x r(1,1) ..."""
    tolerance_max_r: float = 1.0
    """... and its 98th percentile < tolerance_max_r x r(1,1) (a few particles may sit one
    spacing off, swapped with a neighbor), with every destination particle matched (and
    covered, see fill_r) and no birth or death in the last 4 checks."""
    settle_window: int = 500
    """Beyond §4.3: a morph *settles* (stops as converged, ``Morph.settled``) when eps has
    stood at its cap (max(eps_final, eps_max)) for settle_window iterations while its mean
    residual fell by less than settle_drop of itself, under settle_r x r(1,1) with its
    98th percentile under tolerance_max_r, the count within settle_count of the
    destination's and at most that share of its places unmatched or uncovered: the sheet follows the destination no closer at this particle size (a
    sampled cube's edges and corners, an airplane's thin wings: sphere -> cube stood at
    0.104 r(1,1) from iteration 1,700 to 8,000 against the tolerance of 0.08, trading 20
    births and 20 deaths per 100 iterations at its edges). 0 turns it off."""
    held_settle_window: int = 100
    """settle_window of a morph that ends under the cover hold (``cover_hold``): its
    mixed-size physics holds the discs about 0.1 r(1,1) off the destination's covering
    arrangement (the median one-to-one residual of sphere -> the merged, closed
    anatomical.nii at 0.3, 0.095 at ε's cap against the tolerance of 0.09), so it never
    meets the tolerance and only the hold puts the discs on their places; waiting 500
    iterations for the settle test before the hold only delayed it. 0 turns it off."""
    settle_drop: float = 0.01
    """See settle_window."""
    settle_r: float = 0.25
    """See settle_window."""
    settle_count: float = 0.01
    """See settle_window."""
    min_iterations: int = 0
    """Do not stop before this many iterations (nor before the macro is done)."""
    max_iterations: int = 5000
    """Hard stop."""

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "macro":
                if v not in MACRO_MODES:
                    raise ValidationError(f"MorphParams.macro must be one of {MACRO_MODES}, got {v!r}")
                continue
            if f.name == "correspondence":
                if v not in CORRESPONDENCE_MODES:
                    raise ValidationError(f"MorphParams.correspondence must be one of "
                                          f"{CORRESPONDENCE_MODES}, got {v!r}")
                continue
            if isinstance(v, bool) and f.name in ("birth", "balance", "micro", "refine",
                                                          "size_room"):
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValidationError(f"MorphParams.{f.name} must be a finite number, got {v!r}")
            if v < 0:
                raise ValidationError(f"MorphParams.{f.name} must be >= 0, got {v}")
        if not 0 < self.epsilon <= 1:
            raise ValidationError(f"epsilon must be in (0, 1], got {self.epsilon}")
        if 0 < self.growing_ratio < 1:
            raise ValidationError(f"growing_ratio must be 0 (off) or >= 1, got {self.growing_ratio}: "
                                  "below 1 a shrinking morph would count as growing")
        if 0 < self.shrinking_ratio < 1:
            raise ValidationError(f"shrinking_ratio must be 0 (off) or >= 1, got {self.shrinking_ratio}: "
                                  "below 1 a growing morph would count as shrinking")
        if self.shrinking_until < 1:
            raise ValidationError(f"shrinking_until must be >= 1, got {self.shrinking_until}")
        if not 0 < self.shrinking_epsilon <= 1:
            raise ValidationError(f"shrinking_epsilon must be in (0, 1], got {self.shrinking_epsilon}")
        if self.growing_epsilon <= 0 or self.growing_epsilon > 1:
            raise ValidationError(f"growing_epsilon must be in (0, 1], got {self.growing_epsilon}")
        if not 0 < self.fuse_max_fraction <= 1:
            raise ValidationError(f"fuse_max_fraction must be in (0, 1], got {self.fuse_max_fraction}")
        for name in ("spherical_coverage", "spherical_folded", "settle_drop", "settle_count"):
            if getattr(self, name) > 1:
                raise ValidationError(f"MorphParams.{name} is a share, in [0, 1]; got {getattr(self, name)}")
        if self.eps_max < self.epsilon:
            raise ValidationError(f"eps_max ({self.eps_max}) must be >= epsilon ({self.epsilon})")
        if not (math.isfinite(self.eps_final) and self.eps_final > 0):
            raise ValidationError(f"eps_final must be > 0, got {self.eps_final}")
        if int(self.wedges) != self.wedges or self.wedges < 2:
            raise ValidationError(f"wedges must be an integer >= 2, got {self.wedges}")
        for name in ("macro_frames", "event_every", "stall_window", "max_iterations",
                     "death_count", "min_iterations", "schedule_after", "fill_after", "fill_front_after", "stray_component", "stray_neighbors", "birth_min_links", "stray_grace", "cover_hold", "tear_window", "settle_window", "held_settle_window", "repair_every"):
            if int(getattr(self, name)) != getattr(self, name):
                raise ValidationError(f"MorphParams.{name} must be an integer")
        if self.event_every < 1 or self.stall_window < 1 or self.repair_every < 1:
            raise ValidationError("event_every, stall_window and repair_every must be >= 1")
        if self.tear_window < 0:
            raise ValidationError(f"MorphParams.tear_window must be >= 0, got {self.tear_window}")
        if self.neighbor_r <= 1.0:
            raise ValidationError(f"neighbor_r must exceed 1 (the natural spacing), got {self.neighbor_r}")
        if self.cover_hold_deg > 90:
            raise ValidationError(f"cover_hold_deg must be in [0, 90], got {self.cover_hold_deg}")
        if self.eps_growth < 1:
            raise ValidationError("eps_growth must be >= 1")

    def replace(self, **changes) -> "MorphParams":
        """A copy with some fields changed (validated)."""
        names = {f.name for f in fields(self)}
        bad = sorted(set(changes) - names)
        if bad:
            raise ValidationError(f"unknown MorphParams field(s) {bad}; known: {sorted(names)}")
        return replace(self, **changes)
