"""Local surface fits (surfels.surface_fit): where grown particles are placed."""

import numpy as np
import pytest

import surfels
from surfels.surface_fit import fit_patches, neighbourhood, patch_points, widest_gaps
from surfels.system import R11, ParticleSystem


def _on_fit(system, index, theta, dist):
    patches = fit_patches(system, index)
    rows = np.repeat(np.arange(len(index)), len(theta))
    th = np.tile(theta, len(index))
    return patches, patch_points(patches, rows, th, np.full(rows.size, dist))


def test_points_on_a_sphere_fit_lie_on_the_sphere_with_radial_normals():
    R = 6.0
    s = surfels.sphere(R)
    index = np.arange(0, s.n, 7)
    patches, (pts, nrm, tilt) = _on_fit(s, index, np.linspace(0, 2 * np.pi, 6, endpoint=False), R11)
    assert np.abs(np.linalg.norm(pts, axis=1) - R).max() < 5e-3 * R11
    cos = np.einsum("ij,ij->i", nrm, pts / np.linalg.norm(pts, axis=1)[:, None])
    assert np.degrees(np.arccos(np.minimum(cos, 1.0))).max() < 1.0
    # the chord from the parent dips by half its angle on the sphere: d / 2R
    np.testing.assert_allclose(tilt, np.arcsin(R11 / (2 * R)), atol=0.01)
    assert patches.rms.max() < 1e-2


def test_a_hole_rim_fit_extrapolates_onto_the_sphere():
    """A rim particle's neighbours all lie on one side; its slots over the hole still land
    on the sphere (the normals pin the curvature), unlike the flat tangent plane."""
    R = 8.0
    s = surfels.sphere(R)
    pole = np.array([0.0, 0.0, R])
    s.remove(np.linalg.norm(s.positions - pole, axis=1) < 4.0)
    rim = np.flatnonzero(np.linalg.norm(s.positions - pole, axis=1) < 4.0 + 0.8 * R11)
    patches = fit_patches(s, rim)
    # the slot pointing at the pole from each rim particle
    d = pole - s.positions[rim]
    theta = np.arctan2(np.einsum("ij,ij->i", d, patches.v), np.einsum("ij,ij->i", d, patches.u))
    pts, _, _ = patch_points(patches, np.arange(rim.size), theta, np.full(rim.size, R11))
    assert np.abs(np.linalg.norm(pts, axis=1) - R).max() < 0.02 * R11
    flat = s.positions[rim] + R11 * (np.cos(theta)[:, None] * patches.u
                                     + np.sin(theta)[:, None] * patches.v)
    assert np.abs(np.linalg.norm(flat, axis=1) - R).max() > 0.1 * R11
    assert np.all(patches.opening > np.radians(100))  # the hole side is open: they grow


def test_plane_fit_is_flat_and_a_lone_particle_gets_its_tangent_plane():
    p = surfels.plane(6, 6)
    patches = fit_patches(p, np.arange(p.n))
    np.testing.assert_allclose(patches.coef, 0, atol=1e-12)
    assert patches.count.min() >= 3
    lone = ParticleSystem([[1.0, 2.0, 3.0]], [[0.0, 0.6, 0.8]], [2.0])
    one = fit_patches(lone, [0])
    assert one.count.tolist() == [0] and np.isnan(one.phase[0])
    pts, nrm, tilt = patch_points(one, np.zeros(3, dtype=np.int64), np.array([0.0, 1.0, 2.0]),
                                  np.full(3, 2 * R11))
    np.testing.assert_allclose(np.linalg.norm(pts - lone.positions, axis=1), 2 * R11)
    np.testing.assert_allclose((pts - lone.positions) @ lone.normals[0], 0, atol=1e-12)
    np.testing.assert_allclose(nrm, np.repeat(lone.normals, 3, axis=0), atol=1e-12)


def test_fit_follows_a_paraboloid_through_positions_and_normals():
    # z = 0.05 x^2 - 0.03 y^2 sampled on a lattice, normals from the gradient
    g = np.stack(np.meshgrid(np.arange(-5, 6), np.arange(-5, 6)), -1).reshape(-1, 2) * R11
    z = 0.05 * g[:, 0] ** 2 - 0.03 * g[:, 1] ** 2
    n = np.stack([-0.1 * g[:, 0], 0.06 * g[:, 1], np.ones(len(g))], 1)
    s = ParticleSystem(np.column_stack([g, z]), n)
    centre = int(np.argmin(np.linalg.norm(g, axis=1)))
    patches = fit_patches(s, [centre])
    theta = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    pts, nrm, _ = patch_points(patches, np.zeros(12, dtype=np.int64), theta, np.full(12, 2 * R11))
    x, y = pts[:, 0], pts[:, 1]
    assert np.abs(pts[:, 2] - (0.05 * x * x - 0.03 * y * y)).max() < 1e-3 * R11
    want = np.stack([-0.1 * x, 0.06 * y, np.ones(12)], 1)
    want /= np.linalg.norm(want, axis=1)[:, None]
    np.testing.assert_allclose(nrm, want, atol=1e-3)


def test_noise_raises_the_rms_and_other_sheets_stay_out():
    rng = np.random.default_rng(0)
    p = surfels.plane(8, 8)
    quiet = fit_patches(p, np.arange(p.n)).rms.max()
    p.positions[:, 2] += rng.normal(0, 0.2 * R11, p.n)
    assert fit_patches(p, np.arange(p.n)).rms.mean() > 0.1 > quiet
    # a second sheet facing the other way, 0.5 r below, does not enter the fit
    top = surfels.plane(6, 6)
    bottom = top.copy()
    bottom.positions[:, 2] -= 0.5 * R11
    bottom.normals *= -1
    both = ParticleSystem.concatenate([top, bottom])
    np.testing.assert_allclose(fit_patches(both, np.arange(top.n)).coef, 0, atol=1e-12)


def test_openings_of_a_vacancy_a_rim_and_a_skipped_fit():
    p = surfels.plane(8, 8)
    centre = int(np.argmin(np.linalg.norm(p.positions[:, :2], axis=1)))
    site = p.positions[[centre]]
    vacancy = p.subset(np.arange(p.n) != centre)
    count, opening = neighbourhood(vacancy, site, np.array([[0.0, 0, 1]]), np.ones(1), 1.5)
    assert count.tolist() == [6] and np.degrees(opening[0]) == pytest.approx(60, abs=1e-6)
    half = p.subset(p.positions[:, 0] < 0.01)
    _, opening = neighbourhood(half, np.array([[0.5 * R11, 0, 0], [9 * R11, 0, 0]]),
                               np.tile([0.0, 0, 1], (2, 1)), np.ones(2), 1.5)
    assert np.degrees(opening[0]) > 180 and opening[1] == pytest.approx(2 * np.pi)
    patches = fit_patches(p, [centre], min_opening=100)
    assert np.degrees(patches.opening[0]) == pytest.approx(60, abs=1e-6)
    assert patches.count[0] == 0  # closed: not fitted


def test_widest_gaps_wraps_around_and_handles_small_groups():
    g = widest_gaps(np.array([0, 0, 0, 2]), np.radians([-170.0, 0.0, 170.0, 5.0]), 3)
    np.testing.assert_allclose(np.degrees(g), [170.0, 360.0, 360.0])
