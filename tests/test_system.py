"""ParticleSystem validation, editing and rigid transforms."""

import numpy as np
import pytest

import surfels as sf


def make(n=5):
    rng = np.random.default_rng(0)
    return sf.ParticleSystem(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), np.arange(1, n + 1))


def test_construction_normalizes_and_defaults():
    s = sf.ParticleSystem([[0, 0, 0], [1, 0, 0]], [[0, 0, 2], [3, 0, 0]])
    np.testing.assert_allclose(np.linalg.norm(s.normals, axis=1), 1.0)
    assert s.sizes.tolist() == [1.0, 1.0]
    assert s.active.all() and s.oriented.all() and not s.selected.any()
    assert s.velocities.shape == (2, 3)


@pytest.mark.parametrize("kwargs, words", [
    (dict(positions=[[0, 0]], normals=[[0, 0, 1]]), "shape"),
    (dict(positions=[[0, 0, np.nan]], normals=[[0, 0, 1]]), "non-finite"),
    (dict(positions=[[0, 0, 0]], normals=[[0, 0, 0]]), "zero"),
    (dict(positions=[[0, 0, 0]], normals=[[0, 0, 1]], sizes=[-1.0]), "> 0"),
    (dict(positions=[[0, 0, 0]], normals=[[0, 0, 1], [0, 0, 1]]), "rows"),
    (dict(positions="abc", normals=[[0, 0, 1]]), "numeric"),
])
def test_bad_input_raises_surfels_error(kwargs, words):
    with pytest.raises(sf.ValidationError, match=words):
        sf.ParticleSystem(**kwargs)


def test_add_remove_subset_copy_concatenate():
    s = make(5)
    idx = s.add([[9, 9, 9]], [[0, 1, 0]], 2.0, selected=True)
    assert idx.tolist() == [5] and s.n == 6 and s.selected[5] and s.sizes[5] == 2.0
    c = s.copy()
    c.positions[0] += 1
    assert not np.allclose(c.positions[0], s.positions[0])
    sub = s.subset(s.sizes > 3)
    assert sub.sizes.tolist() == [4.0, 5.0]
    s.remove([0, 1])
    assert s.n == 4 and s.sizes[0] == 3.0
    both = sf.ParticleSystem.concatenate([s, sub])
    assert both.n == 6
    with pytest.raises(sf.ValidationError):
        s.remove([99])


def test_rotate_about_centroid_and_translate():
    s = sf.ParticleSystem([[1, 0, 0], [3, 0, 0]], [[1, 0, 0], [1, 0, 0]])
    s.rotate([0, 0, 1], 90)
    np.testing.assert_allclose(s.positions, [[2, -1, 0], [2, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(s.normals, [[0, 1, 0], [0, 1, 0]], atol=1e-12)
    s.translate([1, 1, 1])
    np.testing.assert_allclose(s.centroid, [3, 1, 1])
    with pytest.raises(sf.ValidationError):
        s.rotate([0, 0, 0], 10)


def test_rotation_matrix_is_orthonormal():
    r = sf.rotation_matrix([1, 2, 3], 71)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
