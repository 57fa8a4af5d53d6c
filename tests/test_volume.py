"""Volume -> particles (thesis §7.0): accuracy on analytic surfaces, units, bad volumes."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

import surfels
from surfels.errors import FileFormatError, ValidationError
from surfels.io.volumes import Volume, spacing_affine
from surfels.volume import (IsoSurfaceConstraint, normalize_scale, spacing_filter,
                            surface_polygons)

N = 64
C = (N - 1) / 2


def _grid():
    return np.mgrid[:N, :N, :N].astype(np.float64) - C


def sphere_sdf(radius=20.0):
    g = _grid()
    return np.sqrt((g ** 2).sum(0)) - radius


def torus_sdf(major=18.0, minor=8.0):
    g = _grid()
    q = np.hypot(g[0], g[1]) - major
    return np.hypot(q, g[2]) - minor


def sphere_truth(p, radius=20.0):
    d = p - C
    r = np.linalg.norm(d, axis=1)
    return r - radius, d / r[:, None]


def torus_truth(p, major=18.0, minor=8.0):
    d = p - C
    rho = np.hypot(d[:, 0], d[:, 1])
    q = rho - major
    n = np.stack([q * d[:, 0] / rho, q * d[:, 1] / rho, d[:, 2]], axis=1)
    return np.hypot(q, d[:, 2]) - minor, n / np.linalg.norm(n, axis=1, keepdims=True)


CASES = {"sphere": (sphere_sdf, sphere_truth), "torus": (torus_sdf, torus_truth)}


@pytest.mark.parametrize("shape", ["sphere", "torus"])
@pytest.mark.parametrize("size", [1.0, 2.0])
def test_signed_distance_volumes_64(shape, size):
    make, truth = CASES[shape]
    s = surfels.sample_volume(make(), size=size, iterations=200, iso=0.0)
    assert s.scale == pytest.approx(size) and np.all(s.sizes == 1.0)
    world = s.positions * s.scale
    dist, nrm = truth(world)
    assert np.abs(dist).max() < 0.5                        # within half a voxel
    ang = np.degrees(np.arccos(np.clip(np.sum(nrm * s.normals, axis=1), -1, 1)))
    assert ang.max() < 10.0                                # normals outward, within 10 deg
    d, _ = cKDTree(world).query(world, k=2)
    r = surfels.natural_spacing(size)
    assert abs(np.median(d[:, 1]) / r - 1) < 0.10           # spacing within 10 % of r(s, s)
    assert np.percentile(d[:, 1], 5) / r > 0.9


def test_thesis_settling_without_constraint_drifts_more():
    """attach=False is the thesis' free smoothing: still a sphere, but further off."""
    free = surfels.sample_volume(sphere_sdf(), size=1.0, iterations=200, iso=0.0, attach=False)
    tied = surfels.sample_volume(sphere_sdf(), size=1.0, iterations=200, iso=0.0)
    d_free = np.abs(sphere_truth(free.positions)[0])
    d_tied = np.abs(sphere_truth(tied.positions)[0])
    assert d_tied.mean() < d_free.mean()
    assert d_free.max() < 3.0


def test_spacing_filter_is_the_greedy_cube_check():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 10, size=(3000, 3))
    half = 0.8
    keep = spacing_filter(pts, half)
    k = pts[keep]
    # no two kept points share a cube of half-edge `half`
    cheb = np.abs(k[:, None] - k[None]).max(axis=2)
    np.fill_diagonal(cheb, np.inf)
    assert cheb.min() >= half
    # greedy: every rejected point has an EARLIER kept point in its cube
    idx = np.flatnonzero(keep)
    for i in np.flatnonzero(~keep)[:200]:
        earlier = idx[idx < i]
        assert (np.abs(pts[earlier] - pts[i]).max(axis=1) < half).any()
    assert keep[0]


def test_surface_polygons_normals_point_out_of_either_object():
    ball = -sphere_sdf(15.0)                              # bright ball (MR-like: inside high)
    for data in (ball, -ball):
        surf = surface_polygons(Volume(data, spacing_affine(1.0)), 0.0)
        out = surf["centroids"] - C
        assert np.all(np.sum(out * surf["normals"], axis=1) > 0)
        assert surf["area"] == pytest.approx(4 * np.pi * 15 ** 2, rel=0.03)


def test_voxel_spacing_and_affine_are_honoured():
    # an ellipsoidal SDF sampled on 1 x 1 x 2 voxels is a sphere of radius 12 in the world
    g = np.mgrid[:40, :40, :24].astype(np.float64)
    world = np.stack([g[0] - 20, g[1] - 20, 2 * (g[2] - 12)])
    data = np.sqrt((world ** 2).sum(0)) - 12.0
    aff = spacing_affine((1.0, 1.0, 2.0))
    aff[0, 0] = -1.0                                       # and a flipped x axis
    aff[:3, 3] = [5.0, -3.0, 7.0]
    vol = Volume(data, aff)
    s = surfels.sample_volume(vol, size=1.0, iterations=0, iso=0.0)
    w = s.positions * s.scale
    center = np.array([5.0 - 20, -3.0 + 20, 7.0 + 24])
    r = np.linalg.norm(w - center, axis=1)
    assert np.abs(r - 12).max() < 0.2
    assert np.all(np.sum((w - center) * s.normals, axis=1) / r > np.cos(np.radians(6)))
    # area-true particle count: ~ 4 pi 12^2 / (sqrt(3)/2 a^2) on the world sphere
    a = surfels.rest_spacing(1.0)
    assert s.n == pytest.approx(4 * np.pi * 144 / (np.sqrt(3) / 2 * a * a), rel=0.2)


def test_sub_voxel_particles_come_from_a_resampled_volume():
    from surfels.volume import supersample_for

    surf = surface_polygons(Volume(sphere_sdf(), spacing_affine(1.0)), 0.0)
    assert supersample_for(len(surf["centroids"]), surf["area"], 2.0, N ** 3) == 1
    assert supersample_for(len(surf["centroids"]), surf["area"], 0.25, N ** 3) >= 3
    fine = surface_polygons(Volume(sphere_sdf(), spacing_affine(1.0)), 0.0, supersample=2)
    assert len(fine["centroids"]) > 3.5 * len(surf["centroids"])
    r = np.linalg.norm(fine["centroids"] - C, axis=1)
    assert np.abs(r - 20).max() < 0.05                      # same sphere, world units
    assert fine["area"] == pytest.approx(surf["area"], rel=0.01)


def test_scale_round_trip_through_a_file(tmp_path):
    s = surfels.sample_volume(sphere_sdf(), size=2.0, iterations=0, iso=0.0)
    assert s.scale == 2.0 and s.sizes.min() == 1.0
    surfels.save(s, tmp_path / "s.ply")
    back = surfels.load(tmp_path / "s.ply")
    assert back.scale == pytest.approx(2.0)
    r = np.linalg.norm(back.positions * back.scale - C, axis=1)
    assert np.abs(r - 20).max() < 0.1                      # the volume's own units


def test_normalize_scale_keeps_world_coordinates():
    s = surfels.ParticleSystem(np.eye(3), np.eye(3), [0.5, 1.0, 2.0], scale=3.0)
    world = s.positions * s.scale
    normalize_scale(s)
    assert s.sizes.min() == 1.0 and s.scale == 1.5
    np.testing.assert_allclose(s.positions * s.scale, world)


def test_iso_constraint_projects_to_the_surface():
    hook = IsoSurfaceConstraint(Volume(sphere_sdf(), spacing_affine(1.0)), 0.0, max_step=5)
    p = C + np.array([[22.0, 0, 0], [0, 18.5, 0]])
    q = hook.project(p)
    np.testing.assert_allclose(np.linalg.norm(q - C, axis=1), 20.0, atol=0.05)


def test_auto_iso_and_heterogeneous_volume():
    vol = -sphere_sdf(20.0)
    s = surfels.sample_volume(vol, size=1.0, iterations=10)   # Otsu picks the level
    r = np.linalg.norm(s.positions * s.scale - C, axis=1)
    assert 0 < r.min() and r.max() < 2 * 20
    h = surfels.sample_volume(vol, size=1.0, hetero=0.25, iterations=10, iso=0.0)
    assert h.n < s.n / 2 and h.sizes.min() == pytest.approx(1.0)
    assert h.sizes.max() * h.scale > 2 * s.scale          # larger particles, world units
    r = np.linalg.norm(h.positions * h.scale - C, axis=1)
    assert np.abs(r - 20).max() < 1.0


@pytest.mark.parametrize("dtype, scale", [(np.uint8, 1), (np.float64, 1), (bool, 1), (np.int16, 1000)])
def test_a_mask_is_sampled_halfway_between_its_voxels_not_at_otsus_first_bin(dtype, scale):
    mask = (sphere_sdf(20.0) < 0).astype(dtype) * scale   # 0/1 (or 0/1000) voxels
    assert surfels.volume.auto_iso(mask) == pytest.approx(0.5 * scale)
    s = surfels.sample_volume(mask, size=1.0, iterations=0)
    r = np.linalg.norm(s.positions * s.scale - C, axis=1)
    # the voxel centres inside reach 20 - 0.5 on average; the 0.5 level lies half a voxel
    # out (Otsu's 0.002 put it a whole voxel out: mean radius 20.4)
    assert abs(r.mean() - 20.0) < 0.15
    labels = mask.astype(np.float64) / scale
    labels[(sphere_sdf(8.0) < 0)] = 2.0                  # a label volume 0 / 1 / 2
    assert surfels.volume.auto_iso(labels) in (0.5, 1.5)
    mr = -sphere_sdf(20.0) + np.random.default_rng(0).normal(0, 0.5, mask.shape)
    from skimage.filters import threshold_otsu             # dense values keep Otsu's level
    assert surfels.volume.auto_iso(mr) == threshold_otsu(mr)


def test_one_volume_of_a_4d_series_is_read_by_its_frame(tmp_path):
    import nibabel

    series = np.stack([-sphere_sdf(r) for r in (10.0, 14.0, 18.0)], axis=-1)   # (64, 64, 64, 3)
    nibabel.save(nibabel.Nifti1Image(series.astype(np.float32), np.diag([2.0, 2.0, 2.0, 1.0])),
                 tmp_path / "series.nii.gz")
    np.save(tmp_path / "series.npy", series)
    for name in ("series.nii.gz", "series.npy"):
        vol = surfels.read_volume(tmp_path / name, frame=1)
        assert vol.shape == (64, 64, 64)
        np.testing.assert_allclose(vol.data, series[..., 1], atol=1e-4)
        with pytest.raises(ValidationError, match="a series of 3 3-D volumes: pick one with frame=N"):
            surfels.read_volume(tmp_path / name)
        with pytest.raises(ValidationError, match="frame 3 is out of range"):
            surfels.read_volume(tmp_path / name, frame=3)
    s = surfels.sample_volume(tmp_path / "series.nii.gz", size=1.0, iterations=0, iso=0.0, frame=2)
    r = np.linalg.norm(s.positions * s.scale - 2.0 * C, axis=1)
    assert abs(np.median(r) - 2.0 * 18.0) < 1.0                          # frame 2's sphere
    np.save(tmp_path / "one.npy", series[..., 0])
    with pytest.raises(ValidationError, match="picks a volume out of a 4-D series"):
        surfels.read_volume(tmp_path / "one.npy", frame=0)


def test_bad_volumes_get_clear_errors(tmp_path):
    with pytest.raises(ValidationError, match="constant"):
        surfels.sample_volume(np.zeros((8, 8, 8)))
    nan = sphere_sdf()
    nan[3, 4, 5] = np.nan
    with pytest.raises(ValidationError, match="NaN"):
        surfels.sample_volume(nan, iso=0.0)
    with pytest.raises(ValidationError, match="3-D"):
        surfels.sample_volume(np.ones((8, 8)))
    with pytest.raises(FileFormatError, match="no such file"):
        surfels.sample_volume(tmp_path / "missing.nii.gz")
    (tmp_path / "x.doc").write_text("not a volume")
    with pytest.raises(FileFormatError, match="unknown volume format"):
        surfels.sample_volume(tmp_path / "x.doc")
    with pytest.raises(ValidationError, match="outside the data range"):
        surfels.sample_volume(sphere_sdf(), iso=1e6)
    with pytest.raises(ValidationError, match="size"):
        surfels.sample_volume(sphere_sdf(), size=-1)
    with pytest.raises(ValidationError, match="iterations"):
        surfels.sample_volume(sphere_sdf(), iterations=2.5)


@pytest.mark.parametrize("attach", [True, False])
def test_anatomical_nii_heterogeneous_keeps_the_surface_covered(attach):
    """Issue 16 on real data: nibabel's anatomical.nii, size 0.5, threshold 0.25, K = 10,
    settled on the iso-surface and free: the heterogeneous discs cover the homogeneous
    surface (>= 99 %), their centres stay on it (<= 0.5 r(1,1)), with fewer particles."""
    from surfels import datasets
    from surfels.coverage import coverage

    vol = surfels.read_volume(datasets.anatomical())
    homo = surfels.sample_volume(vol, size=0.5, iterations=10, attach=attach)
    het = surfels.sample_volume(vol, size=0.5, hetero=0.25, iterations=10, attach=attach)
    c = coverage(homo, het)
    assert c.fraction >= 0.99
    assert c.max_centre_distance <= 0.5
    assert homo.n >= (2.0 if attach else 1.6) * het.n          # measured: 2.17x / 1.73x
    assert het.sizes.min() == pytest.approx(1.0) and het.sizes.max() > 2.5
    # the same merge settled without the coverage constraint opens gaps
    bare = surfels.sample_volume(vol, size=0.5, hetero=0.25, iterations=10, attach=attach,
                                 keep_coverage=False)
    assert coverage(homo, bare).fraction < c.fraction


def test_tiny_volumes_raise_before_any_particle_is_made():
    for data in (np.arange(8.0).reshape(2, 2, 2), np.zeros((2, 2, 2)) + np.eye(2)[:, :, None]):
        with pytest.raises(ValidationError, match="at least 4"):
            surfels.sample_volume(data, hetero=0.25)


def _scan_like():
    """A ball cut by the volume's x = 0 face, with an inner bubble and a speck apart."""
    g = np.mgrid[:40, :40, :40].astype(np.float64)
    d = np.sqrt((g[0] - 8.0) ** 2 + (g[1] - 20.0) ** 2 + (g[2] - 20.0) ** 2)
    data = 14.0 - d                                                # ball r 14, cut at x = 0
    bubble = np.sqrt((g[0] - 10.0) ** 2 + (g[1] - 20.0) ** 2 + (g[2] - 20.0) ** 2)
    data = np.minimum(data, bubble - 3.0)                           # a pocket of r 3 inside
    speck = np.sqrt((g[0] - 32.0) ** 2 + (g[1] - 32.0) ** 2 + (g[2] - 32.0) ** 2)
    return Volume(np.maximum(data, 2.0 - speck), np.eye(4)), 0.0   # a speck of r 2 apart


def test_largest_object_keeps_one_closed_surface_of_the_main_object():
    import trimesh
    from scipy import ndimage
    from skimage.measure import marching_cubes

    from surfels.volume import largest_object

    vol, iso = _scan_like()
    raw = ndimage.label(vol.data > iso)[1], ndimage.label(vol.data <= iso)[1]
    assert raw == (2, 2)                          # ball + speck; outside + bubble
    clean = largest_object(vol, iso)
    assert clean.shape == (42, 42, 42)            # padded: the ball met the border
    inside = clean.data > iso
    assert ndimage.label(inside)[1] == 1 and ndimage.label(~inside)[1] == 1
    v, f, _, _ = marching_cubes(clean.data, iso, allow_degenerate=False)
    mesh = trimesh.Trimesh(v, f, process=True)
    assert mesh.is_watertight and mesh.body_count == 1
    # the ball's own surface is where it was: the world frame is kept by the affine
    s = surfels.sample_volume(vol, size=1.0, iterations=0, iso=iso, largest=True)
    w = s.positions * s.scale
    r = np.linalg.norm(w - [8.0, 20.0, 20.0], axis=1)
    side = w[:, 0] > 1.0                          # away from the closing cap at x = -1..0
    assert np.abs(r[side] - 14.0).max() < 0.3
    assert w[:, 0].min() > -1.0 - 1e-9            # the cap is at most one voxel out
    assert not np.any(np.linalg.norm(w - 32.0, axis=1) < 4.0)      # no speck particle
    assert not np.any(np.linalg.norm(w - [10.0, 20.0, 20.0], axis=1) < 5.0)   # no bubble


def test_largest_object_errors_and_an_object_inside_the_volume_is_not_padded():
    from surfels.volume import largest_object

    g = np.mgrid[:24, :24, :24].astype(np.float64) - 11.5
    vol = Volume(8.0 - np.sqrt((g ** 2).sum(0)), np.eye(4))
    assert largest_object(vol, 0.0).shape == (24, 24, 24)
    assert np.array_equal(largest_object(vol, 0.0).data, vol.data)    # nothing to clean
    with pytest.raises(ValidationError, match="outside the data range"):
        largest_object(vol, 100.0)
    with pytest.raises(ValidationError, match="constant"):
        largest_object(Volume(np.zeros((4, 4, 4)), np.eye(4)), 0.0)
    with pytest.raises(ValidationError, match="inside must be"):
        largest_object(vol, 0.0, inside="middle")
