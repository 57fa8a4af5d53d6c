"""Script ``RENDER "file.png"`` and ``CAMERA RESET`` driving the session's camera."""

import imageio.v3 as iio
import numpy as np
import pytest

import surfels
from surfels.session import Session


def test_render_writes_the_sessions_systems(tmp_path):
    s = Session()
    s.execute("MAKE_SPHERE s=1 RADIUS_EQUAL 4")
    s.execute(f'RENDER "{tmp_path / "a.png"}" size="64x48" color=curvature')
    img = iio.imread(tmp_path / "a.png")
    assert img.shape == (48, 64, 3)
    assert np.any(img < 250, axis=2).mean() > 0.2
    # the unfitted session camera is not moved by RENDER
    assert s.camera._fitted is None


def test_render_mesh_of_a_loaded_file_fills_the_picture_as_its_particles_do(tmp_path):
    # a file's scale is not 1: the camera was fitted to the mesh's model units while the
    # mesh was drawn in world units (pymeshlab's airplane at scale 0.018: a 2 x 2 speck)
    ball = surfels.sphere(8.0)
    ball.scale = 0.02
    surfels.save(ball, tmp_path / "ball.ply")
    s = Session()
    s.execute(f'LOAD "{tmp_path / "ball.ply"}"')
    cover = {}
    for name, extra in (("discs", ""), ("mesh", " mesh=on")):
        s.execute(f'RENDER "{tmp_path / name}.png" size="80x60"{extra}')
        cover[name] = np.any(iio.imread(tmp_path / f"{name}.png") < 250, axis=2).mean()
    assert cover["discs"] > 0.2 and cover["mesh"] > 0.8 * cover["discs"], cover


def test_render_follows_the_camera_and_camera_reset(tmp_path):
    s = Session()
    s.execute("MAKE_SPHERE s=1 RADIUS_EQUAL 4")
    sph = s.systems[1]
    s.camera.fit(sph.positions, sph.radii, aspect=64 / 48)
    s.execute(f'RENDER "{tmp_path / "a.png"}" size="64x48"')
    s.camera.zoom(2.0)
    s.execute(f'RENDER "{tmp_path / "b.png"}" size="64x48"')
    s.execute("CAMERA RESET")
    s.execute(f'RENDER "{tmp_path / "c.png"}" size="64x48"')
    a, b, c = (iio.imread(tmp_path / f"{k}.png") for k in "abc")
    cover = [np.any(x < 250, axis=2).mean() for x in (a, b, c)]
    assert cover[1] > 1.5 * cover[0]  # closer: the sphere covers much more of the picture
    assert np.array_equal(a, c)


@pytest.mark.parametrize("line", ['RENDER "x.gif"', 'RENDER "x.png" size="big"',
                                  'RENDER "x.png" colour=size', "RENDER"])
def test_render_errors_are_located(tmp_path, line):
    s = Session()
    s.execute("MAKE_SPHERE s=1 RADIUS_EQUAL 2")
    with pytest.raises(surfels.ScriptError) as err:
        s.execute(line.replace('"x.', f'"{tmp_path}/x.'))
    assert err.value.line == 1
    assert not list(tmp_path.iterdir())
