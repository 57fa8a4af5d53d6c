"""Macro alignment (thesis §4.1): eigen recovers a rotation, rigid aligns chosen vectors."""

import numpy as np
import pytest

import surfels
from surfels.errors import ValidationError
from surfels.morph import eigen_align, principal_axes, rigid_align
from surfels.system import rotation_matrix


def _asymmetric(n=400, seed=0):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3)) * [6.0, 3.0, 1.0]
    pts[:, 0] += 2.0 * rng.exponential(size=n)  # skewed along every axis
    pts[:, 1] += 1.0 * rng.exponential(size=n)
    return pts


@pytest.mark.parametrize("axis,angle", [((1, 2, 3), 37.0), ((0, 0, 1), 170.0), ((1, -1, 0.2), -95.0)])
def test_eigen_recovers_rotation_of_rotated_copy(axis, angle):
    dst = _asymmetric()
    q = rotation_matrix(axis, angle)
    src = (dst - dst.mean(0)) @ q.T + np.array([5.0, -2.0, 9.0])
    m = eigen_align(src, dst)
    assert np.allclose(m.rotation @ q, np.eye(3), atol=1e-6)
    assert np.allclose(m.apply(src), dst, atol=1e-6)
    back = eigen_align(dst, src)
    assert np.allclose(back.rotation, q, atol=1e-6)


def test_eigen_axes_right_handed_and_ordered():
    c, axes, w = principal_axes(_asymmetric(seed=3))
    assert np.all(np.diff(w) <= 0)
    assert np.isclose(np.linalg.det(axes), 1.0)
    assert np.allclose(axes.T @ axes, np.eye(3), atol=1e-12)


def test_eigen_signs_deterministic_for_symmetric_objects():
    # a centrally symmetric ellipsoid: skewness 0, so signs follow the fixed rule
    half = surfels.sphere(6.0).positions * [2.0, 1.0, 0.5]
    pts = np.concatenate([half, -half])
    a1 = principal_axes(pts)[1]
    a2 = principal_axes(pts.copy())[1]
    assert np.array_equal(a1, a2)
    for k in range(2):
        assert a1[np.argmax(np.abs(a1[:, k])), k] > 0
    m = eigen_align(pts, pts)
    assert np.isclose(np.linalg.det(m.rotation), 1.0)


def test_rigid_aligns_chosen_vectors():
    src = _asymmetric(seed=1)
    dst = _asymmetric(seed=2) + 10.0
    m = rigid_align(src, dst, 5, 17)
    u = src[5] - src.mean(0)
    v = dst[17] - dst.mean(0)
    got = m.rotation @ (u / np.linalg.norm(u))
    assert np.allclose(got, v / np.linalg.norm(v), atol=1e-12)
    assert np.allclose(m.apply(src).mean(0), dst.mean(0))
    with pytest.raises(ValidationError):
        rigid_align(src, dst, len(src), 0)


def test_incremental_display():
    dst = _asymmetric()
    q = rotation_matrix((0, 0, 1), 90.0)
    src = dst @ q.T + 20.0
    m = eigen_align(src, dst)
    aligned = m.apply(src)
    assert np.allclose(m.display(aligned, 0.0), src, atol=1e-9)   # frame 0: the source
    assert np.allclose(m.display(aligned, 1.0), aligned, atol=1e-12)
    half = m.display(aligned, 0.5)
    assert np.allclose(half.mean(0), 0.5 * (src.mean(0) + dst.mean(0)), atol=1e-9)
    rf, _ = m.partial(0.5)
    ang = np.degrees(np.arccos((np.trace(rf) - 1) / 2))
    assert np.isclose(ang, 0.5 * m.angle_deg, atol=1e-9)
