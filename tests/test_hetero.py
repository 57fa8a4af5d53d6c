"""Heterogeneous particle generation (thesis §7.1) and mixed-size settling (§5.3.2)."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial import cKDTree

import surfels
from surfels.coverage import CoverageConstraint, coverage
from surfels.errors import ValidationError
from surfels.hetero import (COVER, FLATNESS, MAX_RATIO, Footprint, Rules, heterogenize_groups,
                            heterogenize_pass, touching_size_ratio)
from surfels.system import R11

BUMP_H, BUMP_W = 5.0, 3.0


def bump_plane(n=24):
    """A flat sheet of size-1 particles with a Gaussian bump at the origin."""
    s = surfels.plane(n, n, size=1.0)
    x, y = s.positions[:, 0], s.positions[:, 1]
    g = BUMP_H * np.exp(-(x * x + y * y) / (2 * BUMP_W ** 2))
    z = g
    dzdx, dzdy = -x / BUMP_W ** 2 * g, -y / BUMP_W ** 2 * g
    nrm = np.stack([-dzdx, -dzdy, np.ones_like(x)], axis=1)
    return surfels.ParticleSystem(np.stack([x, y, z], axis=1), nrm, s.sizes, scale=2.0)


def touching(system):
    """|p_i - p_j| / (rad_i + rad_j) to each particle's nearest neighbour in those units."""
    pos, rad = system.positions, system.radii
    d, idx = cKDTree(pos).query(pos, k=13)
    return (d[:, 1:] / (rad[:, None] + rad[idx[:, 1:]])).min(axis=1)


# the implementation before issue 16: §7.1's marking and growth, the area radius at the mean
PREVIOUS = dataclasses.asdict(dataclasses.replace(Rules.thesis(), radius="area"))


def test_thesis_marking_flat_part_collapses_bump_stays_small():
    """§7.1's semantics alone (UNMARKED/SAME, 1.25 growth, std-dev threshold)."""
    src = bump_plane()
    out = surfels.heterogenize(src, 0.1, **PREVIOUS)
    r_in = np.hypot(src.positions[:, 0], src.positions[:, 1])
    r_out = np.hypot(out.positions[:, 0], out.positions[:, 1])
    flat_src = r_in > 3 * BUMP_W
    flat_out = r_out > 3 * BUMP_W
    # the flat part: a few large particles instead of hundreds of small ones
    assert flat_out.sum() < 0.05 * flat_src.sum()
    assert np.median(out.sizes[flat_out]) > 5
    # the bump's flank (steepest slope near r = w) keeps small particles
    flank = (r_out > 0.5 * BUMP_W) & (r_out < 1.5 * BUMP_W)
    assert flank.sum() > 0.5 * ((r_in > 0.5 * BUMP_W) & (r_in < 1.5 * BUMP_W)).sum()
    assert np.median(out.sizes[flank]) < 2
    # the input is not edited, the scale is kept, the area is about conserved
    assert src.n == 24 * 24 and np.all(src.sizes == 1)
    assert out.scale == 2.0
    assert np.sum(out.sizes ** 2) == pytest.approx(np.sum(src.sizes ** 2), rel=0.25)


def test_default_merge_covers_every_input_particle_and_grades_sizes():
    src = bump_plane()
    out, owner = heterogenize_groups(src, 0.1)
    assert out.n < 0.3 * src.n and out.scale == 2.0
    r_in = np.hypot(src.positions[:, 0], src.positions[:, 1])
    r_out = np.hypot(out.positions[:, 0], out.positions[:, 1])
    flat_src, flat_out = r_in > 3 * BUMP_W, r_out > 3 * BUMP_W
    assert flat_out.sum() < 0.2 * flat_src.sum() and np.median(out.sizes[flat_out]) > 2
    flank = (r_out > 0.5 * BUMP_W) & (r_out < 1.5 * BUMP_W)
    assert np.median(out.sizes[flank]) < 2
    # each input particle lies on the disc it went into (the invariant, not a statistic)
    d = src.positions - out.positions[owner]
    h = np.einsum("ij,ij->i", d, out.normals[owner])
    lateral = np.sqrt(np.maximum(np.einsum("ij,ij->i", d, d) - h * h, 0))
    assert np.all(lateral <= COVER * out.radii[owner] + 1e-9)
    assert np.all(np.abs(h) <= FLATNESS * R11 + 1e-9)
    assert coverage(src, out).fraction == 1.0
    assert touching_size_ratio(out) <= MAX_RATIO + 1e-9
    # without the tests the same threshold leaves part of the sheet bare
    assert coverage(src, surfels.heterogenize(src, 0.1, **PREVIOUS)).fraction < 0.99


def test_size_follows_curvature_and_centres_sit_on_the_surface():
    R = 20.0
    s = surfels.sphere(R)
    out, owner = heterogenize_groups(s, 0.25)
    merged = np.bincount(owner, minlength=out.n) > 1
    assert merged.sum() > 50
    # sagitta a^2 / 2R of the disc over the footprint it replaced stays under the tolerance
    a = np.array([np.linalg.norm(s.positions[owner == g] - out.positions[g], axis=1).max()
                  for g in np.flatnonzero(merged)])
    assert np.all(a ** 2 / (2 * R) <= FLATNESS * R11 * 1.05)
    r = np.linalg.norm(out.positions[merged], axis=1)
    assert np.abs(r - R).max() < 0.02                        # on the sphere
    loose = heterogenize_groups(s, 0.25, flatness=np.inf)[0]
    assert loose.sizes.max() > out.sizes.max()               # flatness is what bounds it
    mean = heterogenize_groups(s, 0.25, centre="mean")
    m2 = np.bincount(mean[1], minlength=mean[0].n) > 1
    assert np.mean(np.linalg.norm(mean[0].positions[m2], axis=1) - R) < -0.03   # inside


def test_grading_ratio_and_min_members():
    src = bump_plane()
    two = surfels.heterogenize(src, 0.1, max_ratio=2.0)
    assert touching_size_ratio(two) <= 2.0 + 1e-9
    free = surfels.heterogenize(src, 0.1, max_ratio=None)
    assert touching_size_ratio(free) > 3.0
    _, owner = heterogenize_groups(src, 0.1)
    counts = np.bincount(owner)
    assert not np.any(counts == 2)                           # min_members = 3
    _, owner2 = heterogenize_groups(src, 0.1, min_members=2, max_ratio=None)
    assert np.bincount(owner2).max() > 2


def test_passes_run_until_nothing_changes():
    src = bump_plane()
    out, owner = heterogenize_groups(src, 0.1)
    fp = Footprint.of(src).regrouped(owner)          # what each output particle stands for
    again, group = heterogenize_pass(out, 0.1, footprint=fp)
    assert again.n == out.n
    np.testing.assert_array_equal(group, np.arange(out.n))
    one, _ = heterogenize_pass(src, 0.1, Rules(**PREVIOUS))
    many = surfels.heterogenize(src, 0.1, **PREVIOUS)
    assert many.n < one.n < src.n                            # several passes did work


def test_group_marks_every_particle_once_and_normals_are_means():
    src = bump_plane(20)
    out, group = heterogenize_pass(src, 0.15)
    assert group.shape == (src.n,) and group.min() == 0 and group.max() == out.n - 1
    for g in np.unique(group)[:40]:
        members = np.flatnonzero(group == g)
        if len(members) > 1:
            m = src.normals[members].mean(axis=0)
            np.testing.assert_allclose(out.normals[g], m / np.linalg.norm(m), atol=1e-9)
            dev = np.sqrt(max(0.0, 1 - np.linalg.norm(m) ** 2))
            assert dev < 0.15                                  # the SAME set is flat enough
        else:
            np.testing.assert_allclose(out.positions[g], src.positions[members[0]])


def test_curved_surface_with_a_tiny_threshold_is_unchanged():
    s = surfels.sphere(6.0)
    out = surfels.heterogenize(s, 1e-4)
    assert out.n == s.n and np.all(out.sizes == 1)
    # and a generous one merges most of it, every particle still on the sphere
    out = surfels.heterogenize(s, 0.3)
    assert out.n < s.n / 3
    r = np.linalg.norm(out.positions, axis=1)
    assert np.abs(r - 6).max() < 0.05                       # centres on the surface


def test_thesis_radius_is_larger_than_area_radius():
    a = surfels.heterogenize(bump_plane(), 0.1)
    t = surfels.heterogenize(bump_plane(), 0.1, radius="thesis")
    assert np.sum(t.sizes ** 2) > np.sum(a.sizes ** 2)


def test_mixed_pair_settles_at_rad_a_plus_rad_b():
    s = surfels.ParticleSystem([[0, 0, 0], [4.0, 0, 0]], [[0, 0, 1], [0, 0, 1]], [1.0, 3.0])
    surfels.Simulation(s).step(600)
    d = np.linalg.norm(s.positions[1] - s.positions[0])
    assert d == pytest.approx(float(np.sum(s.radii)), rel=0.02)   # r(1, 3) = rad(1) + rad(3)


def test_heterogeneous_sheet_settles_so_neighbours_touch():
    out = surfels.heterogenize(bump_plane(), 0.1)
    sim = surfels.Simulation(out)
    sim.step(300)
    ratio = touching(out)
    assert abs(np.median(ratio) - 1) < 0.1
    assert np.percentile(ratio, 10) > 0.8
    assert np.all(np.isfinite(out.positions))


def test_settling_under_the_coverage_constraint_keeps_the_surface_closed():
    src = bump_plane()
    het, owner = heterogenize_groups(src, 0.1, **PREVIOUS)
    het, owner = heterogenize_groups(src, 0.1)
    free = het.copy()
    surfels.Simulation(free).step(100)
    held = het.copy()
    sim = surfels.Simulation(held)
    keep = CoverageConstraint(held, src.positions * src.scale, owner, R11 * src.scale,
                              normals=src.normals)
    sim.hooks.append(keep)
    sim.step(100)
    keep.apply(held)
    moved = np.linalg.norm(held.positions - het.positions, axis=1)
    assert np.median(moved) > 1e-3                   # the physics did move them
    assert coverage(src, held).fraction == 1.0
    assert coverage(src, free).fraction < coverage(src, held).fraction
    assert coverage(src, held).max_centre_distance <= 0.25 + 1e-9


def test_validation():
    s = bump_plane(5)
    for bad in (0, -1, np.nan, True):
        with pytest.raises(ValidationError):
            surfels.heterogenize(s, bad)
    with pytest.raises(ValidationError, match="growth"):
        surfels.heterogenize(s, 0.1, growth=1.0)
    with pytest.raises(ValidationError, match="radius"):
        surfels.heterogenize(s, 0.1, radius="big")
    with pytest.raises(ValidationError, match="ParticleSystem"):
        surfels.heterogenize(np.zeros((3, 3)), 0.1)
    assert surfels.heterogenize(surfels.ParticleSystem.empty(), 0.1).n == 0
    capped = surfels.heterogenize(bump_plane(), 0.1, max_size=4.0, max_ratio=None)
    assert capped.sizes.max() <= 4.0 + 1e-9
    for name, bad in (("cover", 0), ("flatness", -1), ("max_ratio", 0.5), ("overlap", 2),
                      ("min_members", 1), ("centre", "middle"), ("max_size", np.inf)):
        with pytest.raises(ValidationError, match=name):
            surfels.heterogenize(s, 0.1, **{name: bad})
    with pytest.raises(TypeError):
        surfels.heterogenize(s, 0.1, colour="red")


def test_merged_colors_and_attributes_are_area_weighted_means_of_the_inputs():
    src = bump_plane()
    rng = np.random.default_rng(5)
    src.sizes[:] = rng.choice([1.0, 1.2], src.n)  # unequal areas: weights matter
    src.set_colors(rng.uniform(0, 1, (src.n, 3)))
    src.set_attribute("heat", rng.normal(size=src.n))
    out, owner = heterogenize_groups(src, 0.1)
    assert out.n < 0.5 * src.n and out.colors.shape == (out.n, 3)
    w = src.sizes ** 2
    total = np.bincount(owner, weights=w, minlength=out.n)
    want = np.stack([np.bincount(owner, weights=w * c, minlength=out.n) for c in src.colors.T],
                    axis=1) / total[:, None]
    np.testing.assert_allclose(out.colors, want, atol=1e-12)
    np.testing.assert_allclose(out.attributes["heat"],
                               np.bincount(owner, weights=w * src.attributes["heat"],
                                           minlength=out.n) / total, atol=1e-12)
    plain = np.bincount(owner, weights=src.attributes["heat"], minlength=out.n) / np.bincount(
        owner, minlength=out.n)
    assert np.abs(plain - out.attributes["heat"]).max() > 1e-3  # not the plain mean
    # a particle left alone keeps its own look exactly
    alone = np.bincount(owner, minlength=out.n) == 1
    assert alone.any()
    member = np.full(out.n, -1)
    member[owner] = np.arange(src.n)
    np.testing.assert_allclose(out.colors[alone], src.colors[member[alone]], atol=1e-15)
