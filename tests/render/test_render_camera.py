"""Camera: look-at, orbit, fit-to-scene, reset, projections."""

import numpy as np
import pytest

import surfels
from surfels.render import Camera
from surfels.render.camera import bounding_sphere, direction


def test_look_at_projects_target_to_image_center():
    cam = Camera().look_at((3.0, -7.0, 2.0), (1.0, 1.0, 1.0))
    px = cam.project(np.array([[1.0, 1.0, 1.0]]), (200, 100))[0]
    assert px[0] == pytest.approx(100.0)
    assert px[1] == pytest.approx(50.0)
    assert px[2] == pytest.approx(np.linalg.norm([2.0, -8.0, 1.0]))


def test_basis_is_orthonormal_with_world_up_on_screen_up():
    cam = Camera.from_view(30, 20, 5.0)
    b = cam.basis()
    assert np.allclose(b @ b.T, np.eye(3), atol=1e-12)
    # a point above the target appears above the image center (row decreases)
    pts = cam.project(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), (100, 100))
    assert pts[1, 1] < pts[0, 1]
    # +x is on the right for the front view
    front = Camera.from_view(0, 0, 5.0)
    pts = front.project(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), (100, 100))
    assert pts[1, 0] > pts[0, 0]


def test_orbit_keeps_distance_and_target_and_turns_by_the_angle():
    cam = Camera.from_view(10, 20, 7.0, target=(1, 2, 3))
    cam.orbit(35, 15)
    assert cam.distance == pytest.approx(7.0)
    assert np.allclose(cam.target, [1, 2, 3])
    assert cam.azimuth == pytest.approx(45.0)
    assert cam.elevation == pytest.approx(35.0)
    assert np.allclose(cam.eye, np.array([1, 2, 3]) + 7.0 * direction(45, 35))


def test_orbit_clamps_at_the_pole():
    cam = Camera.from_view(0, 80, 3.0)
    cam.orbit(0, 30)
    assert 89.0 < cam.elevation < 90.0
    assert np.all(np.isfinite(cam.basis()))


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
@pytest.mark.parametrize("aspect", [0.5, 1.0, 2.0])
def test_fit_keeps_every_point_in_view(projection, aspect):
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(500, 3)) * [5.0, 1.0, 2.0] + [10.0, -3.0, 4.0]
    cam = Camera.from_view(40, 30, projection=projection).fit(pts, aspect=aspect)
    w, h = int(200 * aspect), 200
    px = cam.project(pts, (w, h))
    assert px[:, 0].min() >= 0 and px[:, 0].max() <= w
    assert px[:, 1].min() >= 0 and px[:, 1].max() <= h
    assert px[:, 2].min() > cam.near
    # and the scene is not lost in a corner: it spans a good part of the image
    span = max((px[:, 0].max() - px[:, 0].min()) / w, (px[:, 1].max() - px[:, 1].min()) / h)
    assert span > 0.3


def test_fit_keeps_the_view_direction():
    cam = Camera.from_view(70, -20)
    before = cam.basis()[2].copy()
    cam.fit(np.array([[5.0, 5.0, 5.0], [6.0, 7.0, 8.0]]))
    assert np.allclose(cam.basis()[2], before)


def test_reset_restores_initial_view_and_the_fitted_scene():
    sph = surfels.sphere(4.0, center=(2.0, 0.0, 0.0))
    cam = Camera.from_view(15, 25).fit(sph.positions, sph.radii)
    eye, target = cam.eye.copy(), cam.target.copy()
    cam.orbit(100, -40)
    cam.zoom(3.0)
    assert not np.allclose(cam.eye, eye)
    cam.reset()
    assert np.allclose(cam.eye, eye)
    assert np.allclose(cam.target, target)


def test_reset_of_an_unfitted_camera_is_its_construction():
    cam = Camera.from_view(5, 5, 9.0, projection="orthographic")
    eye = cam.eye.copy()
    cam.look_at((1, 1, 1), (0, 0, 5), up=(0, 1, 0))
    cam.projection = "perspective"
    cam.reset()
    assert np.allclose(cam.eye, eye) and cam.projection == "orthographic"
    assert np.allclose(cam.up, [0, 0, 1])


def test_bounding_sphere_holds_points_with_radii():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-3, 5, size=(200, 3))
    rad = rng.uniform(0, 1, size=200)
    c, r = bounding_sphere(pts, rad)
    assert np.all(np.linalg.norm(pts - c, axis=1) + rad <= r + 1e-9)


@pytest.mark.parametrize("kw", [{"projection": "fisheye"}, {"fov": 0.0}, {"near": -1.0},
                                {"eye": (0, 0, 0), "target": (0, 0, 0)},
                                {"eye": (np.nan, 0, 0)}])
def test_bad_camera_arguments_raise(kw):
    with pytest.raises(surfels.ValidationError):
        Camera(**kw)
