"""Heterogeneous particle generation (thesis §7.1) and mixed-size settling (§5.3.2)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

import surfels
from surfels.errors import ValidationError
from surfels.hetero import heterogenize_pass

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


def test_plane_with_bump_flat_part_collapses_bump_stays_small():
    src = bump_plane()
    out = surfels.heterogenize(src, 0.1)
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


def test_passes_run_until_nothing_changes():
    out = surfels.heterogenize(bump_plane(), 0.1)
    again, group = heterogenize_pass(out, 0.1)
    assert again.n == out.n
    np.testing.assert_array_equal(group, np.arange(out.n))
    one, _ = heterogenize_pass(bump_plane(), 0.1)
    assert out.n < one.n < bump_plane().n                   # several passes did work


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
    assert np.abs(r - 6).max() < 1.5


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
    capped = surfels.heterogenize(bump_plane(), 0.1, max_size=4.0)
    assert capped.sizes.max() <= 4.0 + 1e-9
