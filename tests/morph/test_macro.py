"""Macro alignment (thesis §4.1): eigen recovers a rotation, rigid aligns chosen vectors."""

import numpy as np
import pytest

import surfels
from surfels.errors import ValidationError
from surfels.morph import eigen_align, principal_axes, rigid_align
from surfels.morph.macro import rigid_pair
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


def _sign_ambiguous():
    """Centrally symmetric (p and -p) but not symmetric under any half turn: the third
    moment along every axis is exactly 0, so skew cannot tell an axis' sign."""
    half = _asymmetric(n=300, seed=4)
    half = half - half.mean(0)
    return np.concatenate([half, -half])


def test_eigen_picks_the_sign_choice_that_fits_when_skew_cannot_tell():
    dst = _sign_ambiguous()
    for axis, angle in (((0, 0, 1), 180.0), ((1, 0, 0), 180.0), ((1, 2, 3), 60.0)):
        q = rotation_matrix(axis, angle)
        src = dst @ q.T + [3.0, 1.0, -2.0]
        m = eigen_align(src, dst)
        assert np.isclose(np.linalg.det(m.rotation), 1.0)
        assert np.allclose(m.apply(src), dst, atol=1e-6), (axis, angle)
        assert m.residual < 1e-6 and not m.mirrored


def test_eigen_of_a_mirrored_copy_is_a_proper_rotation_and_says_so():
    dst = _asymmetric(seed=5)
    src = dst * [1.0, 1.0, -1.0] + 4.0            # mirror image: no rotation maps it back
    m = eigen_align(src, dst)
    assert np.isclose(np.linalg.det(m.rotation), 1.0)
    assert m.mirrored and "mirror" in m.note


def test_rigid_without_chosen_particles_picks_the_tips_of_the_largest_axes():
    dst = _asymmetric(seed=6)
    src = (dst - dst.mean(0)) @ rotation_matrix((0, 1, 1), 50.0).T + 7.0
    m = rigid_align(src, dst)
    assert np.isclose(np.linalg.det(m.rotation), 1.0)
    assert "chose" in m.note
    # its chosen tips coincide after the alignment
    i, j = rigid_pair(src, dst)
    assert np.linalg.norm(m.apply(src)[i] - dst[j]) < 1e-6
    with pytest.raises(ValidationError):
        rigid_align(src, dst, 3, None)


def test_display_carries_the_centroid_on_the_straight_line():
    dst = _asymmetric()
    src = dst @ rotation_matrix((0, 0, 1), 40.0).T + 30.0
    m = eigen_align(src, dst)
    drift = m.apply(src) + [2.0, -1.0, 0.5]          # the micro state moved off the dst centroid
    for f in (0.0, 0.3, 0.7, 1.0):
        shown = m.display(drift, f, center=drift.mean(0))
        line = src.mean(0) + f * (dst.mean(0) - src.mean(0))
        off = np.linalg.norm(shown.mean(0) - line)     # the drift, turned, shows only by f
        assert np.isclose(off, f * np.linalg.norm(drift.mean(0) - dst.mean(0)), atol=1e-9)
    assert np.allclose(m.display(drift, 1.0, center=drift.mean(0)), drift, atol=1e-9)


def test_partial_follows_a_changed_transform_and_returns_fresh_arrays():
    # partial keeps its last answer (the morph asks for one fraction many times): it must
    # not outlive a change to the transform, nor hand out arrays a caller could spoil
    from scipy.spatial.transform import Rotation

    from surfels.morph.macro import MacroTransform

    m = MacroTransform(Rotation.from_rotvec([0.0, 0.0, 1.0]).as_matrix(), np.zeros(3), np.ones(3))
    r1, c1 = m.partial(0.5)
    r1[:] = 0.0
    c1[:] = 0.0
    r2, c2 = m.partial(0.5)
    np.testing.assert_allclose(r2, Rotation.from_rotvec([0.0, 0.0, 0.5]).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(c2, 0.5)
    m.rotation = Rotation.from_rotvec([1.0, 0.0, 0.0]).as_matrix()
    m.dst_centroid = np.full(3, 3.0)
    r3, c3 = m.partial(0.5)
    np.testing.assert_allclose(r3, Rotation.from_rotvec([0.5, 0.0, 0.0]).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(c3, 1.5)
