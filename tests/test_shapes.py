"""Primitives: even coverage on the exact surface, outward normals, clear errors."""

import numpy as np
import pytest

import surfels as sf


def nearest_spacing(system):
    from scipy.spatial import cKDTree

    d, _ = cKDTree(system.positions).query(system.positions, k=2)
    return d[:, 1]


def test_sphere_on_its_surface_with_outward_normals_and_even_spacing():
    s = sf.sphere(8.0, size=1.0, center=(1, 2, 3))
    r = np.linalg.norm(s.positions - [1, 2, 3], axis=1)
    np.testing.assert_allclose(r, 8.0, atol=1e-9)
    np.testing.assert_allclose(np.einsum("ij,ij->i", s.normals, (s.positions - [1, 2, 3]) / 8), 1.0)
    nn = nearest_spacing(s)
    assert np.median(nn) == pytest.approx(sf.rest_spacing(), rel=0.1)
    assert nn.min() > 0.8 * sf.rest_spacing()


def test_torus_on_its_surface_with_outward_normals():
    t = sf.torus(9.0, 3.0)
    q = t.positions
    ring = np.hypot(q[:, 0], q[:, 1])
    np.testing.assert_allclose(np.hypot(ring - 9.0, q[:, 2]), 3.0, atol=1e-9)
    core = np.stack([q[:, 0] / ring * 9, q[:, 1] / ring * 9, 0 * ring], 1)
    outward = np.einsum("ij,ij->i", t.normals, (q - core) / 3.0)
    np.testing.assert_allclose(outward, 1.0, atol=1e-9)
    assert np.median(nearest_spacing(t)) == pytest.approx(sf.rest_spacing(), rel=0.1)


def test_plane_is_a_flat_triangular_lattice():
    p = sf.plane(10, 10, size=2.0)
    assert p.n == 100 and np.all(p.positions[:, 2] == 0) and np.all(p.sizes == 2.0)
    np.testing.assert_allclose(nearest_spacing(p), sf.rest_spacing(2.0), rtol=1e-9)


@pytest.mark.parametrize("call", [
    lambda: sf.sphere(-1), lambda: sf.sphere(5, size=0), lambda: sf.torus(3, 5),
    lambda: sf.torus(10, 7, 1e9), lambda: sf.plane(0, 3), lambda: sf.sphere(5, center=(0, 0)),
    lambda: sf.particle((0, 0, np.nan)),
])
def test_bad_shapes_raise(call):
    with pytest.raises(sf.ValidationError):
        call()
