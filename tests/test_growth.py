"""Growing and stretching (thesis 5.6): unit behaviour and the issue's acceptance runs."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

import surfels
from surfels.errors import ValidationError
from surfels.growth import (GROW_MAX_NOISE, Interpolation, free_slots, grow, grow_slots,
                            growth_region, interpolation_of, local_geometry, stretch,
                            sync_interpolation)
from surfels.surface_fit import fit_patches
from surfels.system import R11, ParticleSystem, rotation_matrix


def _pair(d, angle_deg=0.0, active=True):
    """Two size-1 particles d apart along x, normals angle_deg apart as on a circle."""
    t = np.radians(angle_deg) / 2
    return ParticleSystem([[0, 0, 0], [d, 0, 0]], [[-np.sin(t), 0, np.cos(t)],
                                                   [np.sin(t), 0, np.cos(t)]], active=active)


# ------------------------------------------------------------------ stretch
@pytest.mark.parametrize("gap", [1.85, 2.0, 2.45])
def test_stretch_fills_an_opening_at_the_midpoint(gap):
    s = _pair(gap * R11, 30.0)
    new = stretch(s)
    assert new.tolist() == [2]
    np.testing.assert_allclose(s.positions[2], [gap * R11 / 2, 0, 0])
    mean = s.normals[0] + s.normals[1]
    np.testing.assert_allclose(s.normals[2], mean / np.linalg.norm(mean))
    assert s.active[2] and s.oriented[2]


@pytest.mark.parametrize("gap", [1.7, 1.79, 2.51, 2.9])
def test_stretch_ignores_gaps_outside_the_window(gap):
    s = _pair(gap * R11)
    assert stretch(s).size == 0 and s.n == 2


def test_stretch_needs_normals_within_82_degrees():
    assert stretch(_pair(2.0 * R11, 81.0), max_tilt=None).size == 1
    assert stretch(_pair(2.0 * R11, 83.0), max_tilt=None).size == 0
    # by default the opening must also lie within 30 degrees of both tangent planes
    assert stretch(_pair(2.0 * R11, 58.0)).size == 1
    assert stretch(_pair(2.0 * R11, 62.0)).size == 0


def test_stretch_scales_with_sizes():
    # r(1, 3) = 2 r(1,1): a gap of 2 r(1,1) is no opening for them, 4.4 r(1,1) is
    for d, expect in ((2.0 * R11, 0), (4.4 * R11, 1)):
        s = ParticleSystem([[0, 0, 0], [d, 0, 0]], [[0, 0, 1]] * 2, [1.0, 3.0])
        new = stretch(s)
        assert new.size == expect
        if expect:
            assert s.sizes[new[0]] == 2.0


def test_stretch_needs_an_active_particle():
    s = _pair(2.0 * R11, active=False)
    assert stretch(s).size == 0
    s.active[1] = True  # a cool (clamped) partner still counts
    assert stretch(s).size == 1


def test_stretch_respects_clearance_of_old_and_new_particles():
    s = _pair(2.0 * R11)
    s.add([[R11, 0.7 * R11, 0]], [[0, 0, 1]], active=False)  # 0.7 r from the midpoint
    assert stretch(s).size == 0
    # a square 2r x 2r: both diagonals are too long, the four sides propose four
    # midpoints that do not crowd each other; two pairs proposing the same point make one
    s = ParticleSystem([[0, 0, 0], [2 * R11, 0, 0], [0, 0.2, 0], [2 * R11, 0.2, 0]],
                       [[0, 0, 1]] * 4)
    new = stretch(s)
    assert new.size == 1


def test_stretch_does_not_fill_between_two_layers():
    # two stacked sheets 2 r apart: the thesis' rule alone would fill between them
    s = ParticleSystem([[0, 0, 0], [0, 0, 2.0 * R11]], [[0, 0, 1]] * 2)
    assert stretch(s).size == 0
    assert stretch(s, max_tilt=None).size == 1
    tilted = _pair(2.0 * R11)
    tilted.positions[1, 2] = 0.4 * R11  # 11 degrees out of the tangent planes: fine
    assert stretch(tilted).size == 1
    with pytest.raises(ValidationError):
        stretch(_pair(2.0), max_tilt=120.0)


def test_stretch_exclude_filter_blocks_pairs():
    s = _pair(2.0 * R11)
    assert stretch(s, exclude=lambda pairs: np.ones(len(pairs), bool)).size == 0


def test_stretch_validates_arguments():
    with pytest.raises(ValidationError):
        stretch(_pair(2.0), lower=2.5, upper=1.8)
    with pytest.raises(ValidationError):
        stretch(_pair(2.0), max_angle=float("nan"))
    with pytest.raises(ValidationError):
        Interpolation(every=0)


def test_free_slots_greedy_keeps_one_of_two_crowding_candidates():
    s = surfels.particle([10.0, 0, 0])
    pts = np.array([[0, 0, 0], [0.5, 0, 0], [3.0, 0, 0], [10.5, 0, 0]])
    ok = free_slots(s, pts, np.ones(4), 0.8)
    assert ok.tolist() == [True, False, True, False]
    ok = free_slots(s, pts, np.ones(4), 0.8, order=[1, 0, 2, 3])
    assert ok.tolist() == [False, True, True, False]


# --------------------------------------------------------------------- grow
def test_grow_slots_ring_count_and_distance():
    s = ParticleSystem([[0, 0, 0], [5, 0, 0]], [[0, 0, 1], [1, 0, 0]], [1.0, 2.0])
    pts, nrm, sz, parent = grow_slots(s, np.array([0, 1]), size=1.0)
    # circle radius rad(a) + rad(g) over diameter 2 rad(g): 6 for equal sizes, 9 for 2:1
    assert np.bincount(parent).tolist() == [6, 9]
    d = np.linalg.norm(pts - s.positions[parent], axis=1)
    np.testing.assert_allclose(d[parent == 0], R11)
    np.testing.assert_allclose(d[parent == 1], 1.5 * R11)
    # in the tangent plane, evenly spaced
    assert np.allclose((pts - s.positions[parent])[np.arange(15), :] @ np.zeros(3), 0)
    assert np.allclose(np.einsum("ij,ij->i", pts - s.positions[parent], s.normals[parent]), 0)
    ring = pts[parent == 0]
    gaps = np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1)
    np.testing.assert_allclose(gaps, R11)


def test_grow_slots_follow_the_curvature_of_a_sphere():
    R = 6.0
    sph = surfels.sphere(R)
    kappa, phase = local_geometry(sph, np.arange(sph.n))
    assert np.median(kappa) == pytest.approx(1 / R, rel=0.05)
    assert not np.isnan(phase).any()
    pts, nrm, _, parent = grow_slots(sph, np.arange(5), None, 0.0, np.full(5, 1 / R))
    np.testing.assert_allclose(np.linalg.norm(pts, axis=1), R, rtol=1e-9)
    np.testing.assert_allclose(nrm, pts / R, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(pts - sph.positions[parent], axis=1), R11)


def test_grow_fills_a_hole_in_a_sheet_at_lattice_sites():
    full = surfels.plane(8, 8)
    hole = np.linalg.norm(full.positions[:, :2], axis=1) < 2.6
    s = full.subset(~hole)
    s.selected[:] = np.linalg.norm(s.positions[:, :2], axis=1) < 4.5
    for _ in range(6):
        grow(s, select_new=True, within=(np.zeros(3), 4.5))
    assert s.n == full.n  # the removed lattice sites come back ...
    d, _ = cKDTree(full.positions).query(s.positions)
    # ... at the natural spacing r(1,1) from their parents (the sheet rests at 0.99 r)
    assert d.max() < 0.05 * R11


def test_grow_uniform_size_only_around_larger_parents():
    s = ParticleSystem([[0, 0, 0], [50, 0, 0]], [[0, 0, 1]] * 2, [1.0, 2.0], selected=True)
    new = grow(s, size=1.5)
    assert set(np.unique(np.round(s.positions[new, 0] / 50))) == {1.0}
    assert np.all(s.sizes[new] == 1.5)
    with pytest.raises(ValidationError):
        grow(s, size=-1.0)
    for bad in (dict(max_angle=0), dict(max_tilt=float("nan")), dict(max_crowd=1.5),
                dict(min_opening=400), dict(max_noise=0), dict(min_support=-1)):
        with pytest.raises(ValidationError, match=next(iter(bad))):
            grow(s, **bad)
    with pytest.raises(ValidationError, match="min_opening"):
        Interpolation(grow_min_opening=-1)


def test_grow_on_a_sparse_sphere_patch_fills_it():
    """Acceptance: GROW on a highlighted sparse patch fills it; no pair closer than 0.8 r."""
    rng = np.random.default_rng(3)
    R, cap = 8.0, 5.0
    s = surfels.sphere(R)
    pole = np.array([0.0, 0.0, R])
    in_cap = np.linalg.norm(s.positions - pole, axis=1) < cap
    n_cap = int(in_cap.sum())
    s.remove(in_cap & (rng.random(s.n) > 0.3))
    sparse = s.copy()

    def run(system, on):
        sim = surfels.Simulation(system)
        system.selected[:] = np.linalg.norm(system.positions - pole, axis=1) < cap
        sim.cool()
        sim.heat(system.selected)
        sync_interpolation(sim, grow=on, stretch=False, grow_select_new=True,
                           grow_within=(pole, cap), every=5)
        sim.step(300)
        p = system.positions
        g = rng.normal(size=(4000, 3))
        g = R * g / np.linalg.norm(g, axis=1)[:, None]
        g = g[np.linalg.norm(g - pole, axis=1) < cap - 1.0]
        # the patch's own surface: sample the sphere through its current particles
        rad = np.median(np.linalg.norm(p[np.linalg.norm(p - pole, axis=1) < cap], axis=1))
        gap = cKDTree(p).query(g * rad / R)[0].max() / R11
        count = int((np.linalg.norm(p - pole, axis=1) < cap).sum())
        return gap, count

    gap, count = run(s, True)
    assert surfels.neighbor_pairs(s.positions, s.sizes, cutoff=0.8).shape[0] == 0
    assert gap < 1.2
    assert count >= 0.8 * n_cap
    gap_off, count_off = run(sparse, False)
    assert gap_off > 1.2 and count_off < 0.5 * n_cap


# ------------------------------------------------------- issue 17: GROW fills holes
HOLE_SCRIPT = """MAKE_SPHERE s=1 RADIUS_EQUAL 10
HIGHLIGHT 0 0 10 SIZE = 4
PARTICLE DELETE
HIGHLIGHT 0 0 10 SIZE = 7
"""


def _sphere_points(radius, n=20000, seed=0):
    g = np.random.default_rng(seed).normal(size=(n, 3))
    return radius * g / np.linalg.norm(g, axis=1)[:, None]


def _coverage_gap(system, radius=10.0):
    """Largest distance from a point of the original sphere to a particle, in r(1,1)."""
    return cKDTree(system.positions).query(_sphere_points(radius))[0].max() / R11


def _closest_pair(system):
    """Smallest |p_a - p_b| / r(s_a, s_b)."""
    pairs = surfels.neighbor_pairs(system.positions, system.sizes, cutoff=1.0)
    if pairs.shape[0] == 0:
        return np.inf
    d = np.linalg.norm(system.positions[pairs[:, 0]] - system.positions[pairs[:, 1]], axis=1)
    return (d / surfels.natural_spacing(system.sizes[pairs[:, 0]], system.sizes[pairs[:, 1]])).min()


def test_grow_script_closes_the_hole_on_the_sphere():
    """Acceptance (issue 17): INTERPOLATION GROW + ANIMATE 300 closes the deleted cap."""
    ses = surfels.Session()
    ses.run_string(HOLE_SCRIPT)
    s = ses.system
    n0 = s.n
    assert _coverage_gap(s) > 2.0  # the hole
    born = {}

    def at_birth(sim):  # runs after the Interpolation hook, before the step integrates
        for i in range(n0 + len(born), sim.system.n):
            born[i] = np.linalg.norm(sim.system.positions[i])

    ses.run_string("INTERPOLATION GROW MOPS_ON")
    ses.simulation().hooks.append(at_birth)
    ses.run_string("ANIMATE 300")
    s = ses.system
    assert len(born) == s.n - n0 >= 15  # the cap held 21
    assert _coverage_gap(s) < 1.2
    assert _closest_pair(s) >= 0.8
    # grown particles are born on the sphere (the local fit), not in the slot's tangent plane
    assert max(abs(r - 10.0) for r in born.values()) < 0.25 * R11
    # and end no further off it than the physics takes the untouched sphere (issue 17
    # item 2: a settled sphere facets; its pole particles drift 0.6 r in 300 steps)
    grown_off = np.abs(np.linalg.norm(s.positions[n0:], axis=1) - 10.0).max()
    whole = surfels.Session()
    whole.run_string("MAKE_SPHERE s=1 RADIUS_EQUAL 10")
    cap = np.linalg.norm(whole.system.positions - [0, 0, 10], axis=1) < 4
    whole.run_string("ANIMATE 300")
    assert grown_off <= np.abs(np.linalg.norm(whole.system.positions, axis=1) - 10.0).max()
    # nor do they stand out of the sheet around them more than the intact sphere's own
    # cap does (its faceting): each against a sphere through the untouched particles
    # within 4 r (measured: 0.23 r grown, 0.33 r intact)
    assert _bump(s.positions[n0:], s.positions[:n0]) <= _bump(
        whole.system.positions[cap], whole.system.positions[~cap])
    assert s.selected[n0:].all()  # the grown particles joined the growth


def _bump(patch, around):
    """Largest distance, in r(1,1), of a patch particle from the least-squares sphere
    through the ``around`` particles within 4 r(1,1) of it."""
    off = 0.0
    for p in patch:
        c, rad = _sphere_fit(around[np.linalg.norm(around - p, axis=1) < 4 * R11])
        off = max(off, abs(np.linalg.norm(p - c) - rad) / R11)
    return off


def _sphere_fit(points):
    """Least-squares sphere through (M, 3) points: (center (3,), radius)."""
    a = np.c_[2 * points, np.ones(len(points))]
    x = np.linalg.lstsq(a, (points ** 2).sum(axis=1), rcond=None)[0]
    return x[:3], float(np.sqrt(x[3] + x[:3] @ x[:3]))


@pytest.mark.parametrize("direction, hole, region", [
    ((1.0, 0.0, 0.0), 4, 7),             # on the equator
    ((0.6, 0.48, 0.64), 4, 7),           # anywhere: one birth there comes at step ~240
    ((0.0, 0.0, 1.0), 6, 9),             # a wider hole (45 particles deleted)
])
def test_grow_closes_holes_anywhere_with_births_on_the_local_surface(direction, hole, region):
    """Acceptance (issue 17) beyond the pole: the gap closes, no pair below 0.8 r, and each
    particle is born on the surface through its neighbours at that moment (a least-squares
    sphere through every particle within 3 r, an independent check of the quadric fit):
    births while the physics has barely moved the sphere (the first 10 steps) are within
    0.25 r of R = 10, later ones (openings the settling sheet tears) on the faceted sheet."""
    x, y, z = 10.0 * np.asarray(direction)
    ses = surfels.Session()
    ses.run_string(f"MAKE_SPHERE s=1 RADIUS_EQUAL 10\nHIGHLIGHT {x} {y} {z} SIZE = {hole}\n"
                   f"PARTICLE DELETE\nHIGHLIGHT {x} {y} {z} SIZE = {region}\n"
                   "INTERPOLATION GROW MOPS_ON")
    n0 = ses.system.n
    assert _coverage_gap(ses.system) > 2.0
    births = []  # (iteration, off R = 10, off the local fit), all in r(1,1)

    def at_birth(sim):
        p = sim.system.positions
        for i in range(n0 + len(births), sim.system.n):
            near = np.linalg.norm(p - p[i], axis=1) < 3 * R11
            near[i] = False
            c, rad = _sphere_fit(p[near])
            births.append((sim.iteration, abs(np.linalg.norm(p[i]) - 10.0) / R11,
                           abs(np.linalg.norm(p[i] - c) - rad) / R11))

    ses.simulation().hooks.append(at_birth)
    ses.run_string("ANIMATE 300")
    s = ses.system
    b = np.array(births)
    assert len(b) == s.n - n0 >= 0.7 * (surfels.sphere(10.0).n - n0)
    assert _coverage_gap(s) < 1.2
    assert _closest_pair(s) >= 0.8
    early = b[:, 0] <= 10
    assert early.sum() >= 0.75 * len(b) and b[early, 1].max() < 0.25
    assert b[:, 2].max() < 0.1


def test_grow_particles_passes_close_the_hole_on_the_sphere():
    """GROW_PARTICLES n without physics: each pass grows around the last one's particles."""
    ses = surfels.Session()
    ses.run_string(HOLE_SCRIPT + "GROW_PARTICLES 10")
    s = ses.system
    n0 = 483 - 21
    assert _coverage_gap(s) < 1.2
    assert _closest_pair(s) >= 0.8
    assert np.abs(np.linalg.norm(s.positions[n0:], axis=1) - 10.0).max() < 0.25 * R11
    # the fitted normals are the sphere's
    cos = np.einsum("ij,ij->i", s.normals[n0:], s.positions[n0:] / 10.0)
    assert cos.min() > np.cos(np.radians(3.0))
    one = surfels.Session()
    one.run_string(HOLE_SCRIPT + "GROW_PARTICLES 1")
    assert one.system.n < s.n  # one pass is one ring


@pytest.mark.parametrize("prep", ["fresh", "settled", "jittered", "torus"])
def test_grow_on_a_covered_sphere_adds_at_most_one_percent(prep):
    """Acceptance (issue 17): HIGHLIGHT ALL + INTERPOLATION GROW on a covered sphere (and
    a covered torus 8/3, whose fits are noisier: RMS residual up to 0.10 r)."""
    ses = surfels.Session()
    settle = "\nANIMATE 300" if prep == "settled" else ""
    ses.run_string("MAKE_TORUS 8 3 SIZE = 1" if prep == "torus"
                   else "MAKE_SPHERE s=1 RADIUS_EQUAL 10" + settle)
    if prep == "jittered":
        rng = np.random.default_rng(2)
        ses.system.positions += rng.normal(0, 0.1 * R11, ses.system.positions.shape)
    n0 = ses.system.n
    ses.run_string("HIGHLIGHT ALL\nINTERPOLATION GROW MOPS_ON\nANIMATE 300")
    assert ses.system.n - n0 <= 0.01 * n0


def test_grow_skips_noisy_and_stray_parents():
    rng = np.random.default_rng(0)
    p = surfels.plane(8, 8)
    hole = np.linalg.norm(p.positions[:, :2], axis=1) < 2.6
    noisy = p.subset(~hole)
    noisy.positions[:, 2] += rng.normal(0, 0.3 * R11, noisy.n)
    noisy.selected[:] = True
    noisy.velocities[:, 0] = np.arange(noisy.n)  # a grown particle takes its parent's
    rms = fit_patches(noisy, np.arange(noisy.n)).rms
    assert (rms > GROW_MAX_NOISE).sum() > noisy.n // 2
    free = noisy.copy()
    new = grow(free, max_noise=None)
    assert (rms[free.velocities[new, 0].astype(int)] > GROW_MAX_NOISE).any()
    new = grow(noisy)
    assert new.size > 0 and np.all(rms[noisy.velocities[new, 0].astype(int)] <= GROW_MAX_NOISE)
    # a lone particle is no surface: the hook does not grow around it, one pass does
    lone = surfels.particle([0.0, 0, 0])
    lone.selected[:] = True
    sim = surfels.Simulation(lone)
    sim.dynamics = False
    sync_interpolation(sim, grow=True, stretch=False)
    sim.step(3)
    assert lone.n == 1
    assert grow(lone).size == 6


def test_spreading_growth_stays_in_the_selections_region():
    """Grown particles join the selection, but the region is the one the user selected:
    an open sheet's rim (sparse for ever) grows into that ball only."""
    s = surfels.plane(12, 12)
    s.selected[:] = np.linalg.norm(s.positions[:, :2] - s.positions[0, :2], axis=1) < 3.0
    center, rad = growth_region(s)
    sim = surfels.Simulation(s)
    sim.dynamics = False
    hook = sync_interpolation(sim, grow=True, stretch=False)
    sim.step(40)
    assert hook.created > 0 and s.selected.sum() > hook.created
    assert np.linalg.norm(s.positions[-hook.created:] - center, axis=1).max() <= rad + 1e-9
    assert _closest_pair(s) >= 0.8
    before = s.n
    sim.step(20)
    assert s.n == before  # the ball is full: growth has stopped


# --------------------------------------------------------------- acceptance
def _pulled_sheet(on: bool, pull: float = 4.0, steps: int = 500):
    """A 10x10 sheet in a tilted plane, two opposite edges pulled apart by pull spacings."""
    s = surfels.plane(10, 10)
    a = surfels.rest_spacing(1.0)
    x = s.positions[:, 0].copy()
    left = np.flatnonzero(x < x.min() + 0.6 * a)
    right = np.flatnonzero(x > x.max() - 0.6 * a)
    rot = rotation_matrix([1.0, 2.0, 0.5], 35.0)
    s.apply_rotation(rot, np.zeros(3))
    axis = rot @ np.array([1.0, 0.0, 0.0])
    s.active[left] = False
    s.active[right] = False
    sim = surfels.Simulation(s)
    step = pull * a / steps

    def mover(sim):
        sim.system.positions[left] -= step * axis
        sim.system.positions[right] += step * axis

    sim.hooks.append(mover)
    sync_interpolation(sim, grow=False, stretch=on)
    sim.step(steps)
    # back to the sheet's frame: x along the pull, z off the plane
    p = s.positions @ rot
    xl, xr = p[left, 0].max(), p[right, 0].min()
    half = 0.3 * (p[:, 1].max() - p[:, 1].min())
    gx, gy = np.meshgrid(np.linspace(xl, xr, 80), np.linspace(-half, half, 25))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
    gap = cKDTree(p[:, :2]).query(grid)[0].max() / R11
    return s, p, gap


def test_pulled_sheet_with_stretch_stays_whole():
    s, p, gap = _pulled_sheet(True)
    assert s.n > 110
    assert gap < 1.2
    # every particle (the new ones included) on the best-fit plane
    c = s.positions.mean(axis=0)
    normal = np.linalg.svd(s.positions - c)[2][2]
    assert np.abs((s.positions - c) @ normal).max() < 0.1 * R11


def test_pulled_sheet_without_stretch_tears():
    s, p, gap = _pulled_sheet(False)
    assert s.n == 100
    assert gap > 1.2


def test_stretch_does_not_breed_on_a_jittered_sheet():
    rng = np.random.default_rng(1)
    s = surfels.plane(12, 12)
    s.positions += rng.uniform(-0.1 * R11, 0.1 * R11, s.positions.shape)
    n0 = s.n
    sim = surfels.Simulation(s)
    hook = interpolation_of(sim)
    hook.stretch = True
    counts = []
    for _ in range(10):
        sim.step(100)
        counts.append(s.n)
    assert max(abs(c - n0) for c in counts) <= 0.05 * n0
    assert hook.created == s.n - n0


def test_interpolation_toggles_and_every():
    s = _pair(2.0 * R11)
    sim = surfels.Simulation(s)
    sim.dynamics = False
    h = interpolation_of(sim)
    assert interpolation_of(sim) is h and sim.hooks.count(h) == 1
    sim.step(3)
    assert s.n == 2  # both heuristics off by default
    h.stretch, h.every = True, 2
    sim.step(1)  # iteration 3: not a multiple of 2
    assert s.n == 2
    sim.step(1)
    assert s.n == 3 and h.created == 1
    with pytest.raises(ValidationError):
        sync_interpolation(sim, True, True, no_such_option=1)


def test_local_geometry_and_growth_on_two_coincident_sheets_stay_finite():
    # issue 21: local_geometry divided by zero on two coincident sheets
    import warnings

    sheet = surfels.plane(6, 6, 1.0)
    twice = ParticleSystem.concatenate([sheet, sheet.copy()])
    tilted = twice.copy()
    tilted.normals[sheet.n:] = rotation_matrix((1, 0, 0), 10.0) @ np.array([0, 0, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")           # 0/0 and x/0 warned and gave NaN / inf
        for system in (twice, tilted):
            kappa, phase = local_geometry(system, np.arange(system.n))
            assert np.isfinite(kappa).all() and np.isfinite(phase).all()
        kappa, _ = local_geometry(twice, np.arange(twice.n))
        assert np.abs(kappa).max() < 1e-12        # a plane, twice, is still flat
        # the nearest neighbor named is a real one, not the copy underneath
        _, phase = local_geometry(twice, [0])
        _, alone = local_geometry(sheet, [0])
        assert phase[0] == pytest.approx(alone[0])
        twice.selected[:] = True
        grow(twice)
        assert np.isfinite(twice.positions).all() and np.isfinite(twice.normals).all()


def test_stretch_sites_take_given_pairs_as_their_own_build():
    """A caller's neighbor_pairs at cutoff=upper (the morph's births' wide list) gives the
    very sites a fresh build gives; pairs of another system are refused."""
    from surfels.growth import stretch_sites
    from surfels.physics.neighbors import neighbor_pairs

    s = surfels.sphere(8.0)
    rng = np.random.default_rng(12)
    s.remove(rng.random(s.n) < 0.25)   # openings to fill
    pairs = neighbor_pairs(s.positions, s.sizes, cutoff=2.6)
    ref = stretch_sites(s, 1.6, 2.6, max_angle=60.0, clearance=0.78)
    got = stretch_sites(s, 1.6, 2.6, max_angle=60.0, clearance=0.78, pairs=pairs)
    assert ref[0].shape[0] > 0
    for a, b in zip(got, ref):
        assert a.tobytes() == b.tobytes()
    with pytest.raises(ValidationError):
        stretch_sites(s, 1.6, 2.6, pairs=pairs + s.n)
