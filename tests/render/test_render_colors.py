"""Coloring by attribute: system, size, selection, pair, curvature (normal sigma)."""

import numpy as np
import pytest

import surfels
from surfels.render import normal_deviation, particle_colors
from surfels.render.colors import HIGHLIGHT, NEUTRAL, PALETTE, categorical, colormap


def test_normal_deviation_is_zero_on_a_plane_and_grows_with_curvature():
    flat = normal_deviation(surfels.plane(12, 12))
    assert np.allclose(flat, 0.0, atol=1e-7)
    big = np.median(normal_deviation(surfels.sphere(12.0)))
    small = np.median(normal_deviation(surfels.sphere(4.0)))
    assert 0 < big < small
    # about d / (sqrt 2 R) for neighbors at spacing d on a sphere of radius R: the ratio
    # of the two follows the radii
    assert small / big == pytest.approx(3.0, rel=0.25)


def test_normal_deviation_matches_brute_force():
    rng = np.random.default_rng(0)
    s = surfels.sphere(5.0)
    s.normals[:] = surfels.system.normalize_rows(s.normals + 0.2 * rng.normal(size=(s.n, 3)))
    got = normal_deviation(s, cutoff=1.5)
    d = np.linalg.norm(s.positions[:, None] - s.positions[None], axis=2)
    near = d < 1.5 * surfels.natural_spacing(s.sizes[:, None], s.sizes[None])
    for i in range(0, s.n, 17):
        nb = s.normals[near[i]]
        mean = nb.mean(axis=0)
        want = np.sqrt(np.mean(np.sum((mean - nb) ** 2, axis=1)))
        assert got[i] == pytest.approx(want, abs=1e-9)


def test_system_colors_are_distinct_per_system():
    a, b = surfels.sphere(2.0), surfels.plane(3, 3)
    ca, cb = particle_colors([a, b], "system")
    assert np.allclose(ca, PALETTE[0]) and np.allclose(cb, PALETTE[1])


def test_selection_and_active_highlight():
    s = surfels.plane(4, 4)
    s.selected[:3] = True
    (c,) = particle_colors([s], "selection")
    assert np.allclose(c[:3], HIGHLIGHT) and np.allclose(c[3:], NEUTRAL)
    s.active[:] = False
    s.active[5] = True
    (c,) = particle_colors([s], "active")
    assert np.allclose(c[5], HIGHLIGHT) and np.allclose(np.delete(c, 5, axis=0), NEUTRAL)


def test_pair_colors_follow_pair_ids():
    a, b = surfels.plane(4, 4), surfels.plane(4, 4)
    ids_a = np.arange(16) % 7 + 20
    ids_b = ids_a[::-1].copy()
    ids_b[0] = -1
    ca, cb = particle_colors([a, b], "pair", pairs=[ids_a, ids_b])
    # the same pair id gets the same color in both systems, different ids differ
    for k in range(1, 16):
        j = int(np.nonzero(ids_a == ids_b[k])[0][0])
        assert np.allclose(cb[k], ca[j])
    assert len({tuple(np.round(c, 4)) for c in ca}) == 7
    assert np.allclose(cb[0], NEUTRAL)
    with pytest.raises(surfels.ValidationError):
        particle_colors([a], "pair")


def test_size_and_curvature_use_the_colormap_range():
    s = surfels.plane(3, 3)
    s.sizes[:] = np.linspace(1.0, 2.0, s.n)
    (c,) = particle_colors([s], "size")
    assert np.allclose(c[0], colormap([0.0], 0, 1)[0])
    assert np.allclose(c[-1], colormap([1.0], 0, 1)[0])
    (c2,) = particle_colors([s], "size", vrange=(0.0, 4.0))
    assert np.allclose(c2[-1], colormap([0.5], 0, 1)[0], atol=1e-6)
    (cc,) = particle_colors([surfels.sphere(3.0)], "curvature")
    assert cc.shape == (surfels.sphere(3.0).n, 3)


def test_categorical_ids_are_distinct_and_stable():
    c = categorical(np.arange(200))
    assert len({tuple(np.round(x, 3)) for x in c}) > 190
    assert np.allclose(categorical([57])[0], c[57])


def test_array_and_rgb_colors():
    s = surfels.plane(3, 3)
    (c,) = particle_colors([s], (0.1, 0.2, 0.3))
    assert np.allclose(c, [0.1, 0.2, 0.3])
    rgb = np.random.default_rng(1).uniform(size=(s.n, 3))
    (c,) = particle_colors([s], [rgb])
    assert np.allclose(c, rgb, atol=1e-6)
    with pytest.raises(surfels.ValidationError):
        particle_colors([s], [np.zeros(s.n + 1)])


def test_rgb_draws_the_particles_own_colors_and_is_the_default_when_they_have_some():
    from surfels.render.colors import named_colormap

    s = surfels.sphere(5.0)
    s.set_colors(np.where(s.positions[:, 2:3] > 0, [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]))
    bare = surfels.plane(3, 3)
    rgb = particle_colors([s, bare], "rgb")
    np.testing.assert_allclose(rgb[0], s.colors, atol=1e-7)
    np.testing.assert_allclose(rgb[1], np.tile(NEUTRAL, (bare.n, 1)), atol=1e-7)
    for default in (None, "auto"):
        np.testing.assert_array_equal(particle_colors([s, bare], default)[0], rgb[0])
        np.testing.assert_array_equal(particle_colors([bare], default)[0],
                                      particle_colors([bare], "system")[0])
    s.set_attribute("height", s.positions[:, 2])
    np.testing.assert_allclose(particle_colors([s], "height")[0], colormap(s.positions[:, 2]))
    gray = named_colormap([0.0, 0.5, 1.0], "gray")
    np.testing.assert_allclose(gray, [[0, 0, 0], [0.5, 0.5, 0.5], [1, 1, 1]], atol=1e-7)
    with pytest.raises(surfels.ValidationError, match="colormap"):
        named_colormap([0.0], "jet")


def test_rendered_frame_shows_the_colors():
    from surfels.render.frame import render_frame

    s = surfels.sphere(5.0)
    top = s.positions[:, 2] > 0  # z is up in the fitted view
    s.set_colors(np.where(top[:, None], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]))
    img = render_frame(s, size=(120, 120), view=(0, 0)).astype(int)  # default: rgb
    upper, lower = img[20:55, 40:80].reshape(-1, 3), img[65:100, 40:80].reshape(-1, 3)
    upper, lower = upper[upper.min(axis=1) < 200], lower[lower.min(axis=1) < 200]  # no bg
    red = (upper[:, 0] > 2 * upper[:, 2] + 20).mean()
    blue = (lower[:, 2] > lower[:, 0] + 15).mean()  # back faces lean to back_color a little
    assert red > 0.8 and blue > 0.8, (red, blue)
