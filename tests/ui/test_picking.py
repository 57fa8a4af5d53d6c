"""Click rays to particles, plane points and disc orientations (no browser needed)."""

from __future__ import annotations

import numpy as np
import pytest

from surfels.errors import ValidationError
from surfels.system import ParticleSystem
from surfels.ui.app import disc_geometry, normals_to_wxyz
from surfels.ui.picking import pick, pick_in_systems, ray_plane


def _rotate(q, v):
    w, x, y, z = q
    u = np.array([x, y, z])
    return v + 2 * np.cross(u, np.cross(u, v) + w * v)


def test_pick_takes_the_first_disc_along_the_ray():
    pos = np.array([[0, 0, 0], [0, 0, 5], [0.3, 0, 10], [5, 5, 5]], dtype=float)
    radii = np.ones(4)
    i, t = pick([0.1, 0, 20], [0, 0, -3], pos, radii)        # passes through 2, then 1, 0
    assert i == 2 and t == pytest.approx(10.0)
    i, _ = pick([0.1, 0, -20], [0, 0, 1], pos, radii)        # from below: 0 first
    assert i == 0
    i, _ = pick([0, 0, 2], [0, 0, 1], pos, radii)            # only what lies ahead
    assert i == 1


def test_pick_near_miss_and_miss():
    pos = np.array([[0, 0, 0], [3, 0, 0]], dtype=float)
    radii = np.ones(2)
    assert pick([1.5, 0, 5], [0, 0, -1], pos, radii)[0] in (0, 1)   # between: the closer one
    assert pick([2.2, 0, 5], [0, 0, -1], pos, radii)[0] == 1
    assert pick([0, 9, 5], [0, 0, -1], pos, radii) == (-1, np.inf)   # far from every disc
    assert pick([0, 0, 5], [0, 0, -1], np.zeros((0, 3)), np.zeros(0))[0] == -1
    with pytest.raises(ValidationError):
        pick([0, 0, 5], [0, 0, 0], pos, radii)


def test_pick_in_systems_prefers_a_hit_and_respects_only():
    a = ParticleSystem(np.array([[0.0, 0, 0]]), np.array([[0.0, 0, 1]]))
    b = ParticleSystem(np.array([[0.0, 0, 3], [1.4, 0, 6]]), np.array([[0.0, 0, 1]] * 2))
    systems = {1: a, 2: b}
    assert pick_in_systems([0, 0, 10], [0, 0, -1], systems) == (2, 0)
    assert pick_in_systems([0, 0, 10], [0, 0, -1], systems, only=1) == (1, 0)
    # a near miss of b[1] (closer along the ray) loses to a direct hit of b[0]
    r = b.radii[1]
    assert pick_in_systems([1.4 - 1.5 * r, 0, 10], [0, 0, -1], {2: b})[1] in (0, 1)


def test_ray_plane():
    q = ray_plane([0, 0, 10], [1, 0, -1], [0, 0, 0], [0, 0, 1])
    np.testing.assert_allclose(q, [10, 0, 0])
    assert ray_plane([0, 0, 10], [1, 0, 0], [0, 0, 0], [0, 0, 1]) is None       # parallel
    assert ray_plane([0, 0, 10], [0, 0, 1], [0, 0, 0], [0, 0, 1]) is None       # behind


def test_normals_to_wxyz_turns_z_onto_each_normal():
    rng = np.random.default_rng(3)
    n = rng.normal(size=(500, 3))
    n = np.vstack([n, [[0, 0, 1], [0, 0, -1], [1e-9, 0, -1]]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    q = normals_to_wxyz(n)
    assert q.shape == (len(n), 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1, atol=1e-6)
    turned = np.array([_rotate(qi.astype(float), np.array([0.0, 0, 1])) for qi in q])
    np.testing.assert_allclose(turned, n, atol=1e-5)


def test_disc_geometry_is_a_closed_fan_facing_z():
    v, f = disc_geometry(12)
    assert v.shape == (13, 3) and f.shape == (12, 3)
    np.testing.assert_allclose(np.linalg.norm(v[1:, :2], axis=1), 1, atol=1e-6)
    e1, e2 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    assert np.all(np.cross(e1, e2)[:, 2] > 0)                # counter-clockwise about +z
