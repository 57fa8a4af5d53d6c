"""PLY particle files carry colors (red green blue uchar) and named float attributes,
readable by trimesh and plyfile; colored PLY files of other writers load with their colors."""

import numpy as np
import pytest

import surfels as sf


def painted(n_scale=5.0):
    s = sf.sphere(n_scale)
    rng = np.random.default_rng(0)
    s.set_colors(rng.integers(0, 256, (s.n, 3)).astype(np.uint8))
    s.set_attribute("intensity", rng.normal(size=s.n))
    return s


@pytest.mark.parametrize("ascii", [False, True])
def test_colors_and_attributes_round_trip(tmp_path, ascii):
    s = painted()
    sf.save(s, tmp_path / "c.ply", ascii=ascii)
    back = sf.load(tmp_path / "c.ply")
    np.testing.assert_array_equal(np.rint(back.colors * 255), np.rint(s.colors * 255))
    np.testing.assert_allclose(back.attributes["intensity"], s.attributes["intensity"], rtol=1e-6)
    assert set(back.attributes) == {"intensity"}


def test_surfels_ply_opens_with_colors_in_trimesh_and_plyfile(tmp_path):
    import plyfile
    import trimesh

    s = painted()
    sf.save(s, tmp_path / "c.ply")
    want = np.rint(s.colors * 255).astype(np.uint8)
    cloud = trimesh.load(tmp_path / "c.ply")
    np.testing.assert_array_equal(np.asarray(cloud.colors)[:, :3], want)
    v = plyfile.PlyData.read(str(tmp_path / "c.ply"))["vertex"].data
    assert v.dtype["red"] == np.uint8
    np.testing.assert_array_equal(np.stack([v["red"], v["green"], v["blue"]], 1), want)
    np.testing.assert_allclose(v["intensity"], s.attributes["intensity"], rtol=1e-6)


def test_trimesh_written_colored_ply_loads_with_its_colors(tmp_path):
    import trimesh

    rng = np.random.default_rng(1)
    pts = rng.normal(size=(300, 3))
    rgba = np.c_[rng.integers(0, 256, (300, 3)), np.full(300, 255)].astype(np.uint8)
    trimesh.PointCloud(pts, colors=rgba).export(tmp_path / "cloud.ply")
    mesh = trimesh.creation.icosphere(2)
    mesh.visual.vertex_colors = np.tile([10, 200, 30, 255], (len(mesh.vertices), 1))
    mesh.export(tmp_path / "mesh.ply")
    cloud = sf.load(tmp_path / "cloud.ply")
    np.testing.assert_array_equal(np.rint(cloud.colors * 255), rgba[:, :3])
    assert cloud.attributes == {}  # alpha is not an attribute
    with pytest.raises(sf.errors.FileFormatError, match="a triangle mesh .* sample it"):
        sf.load(tmp_path / "mesh.ply")   # a mesh's vertices are no particles: sample it


def test_float_colors_of_open3d_layout_and_bad_colors(tmp_path):
    from plyfile import PlyData, PlyElement

    def write(red, name):
        v = np.zeros(4, dtype=[(k, "<f4") for k in ("x", "y", "z", "red", "green", "blue")])
        v["x"] = np.arange(4)
        v["y"] = [0, 1, 0, 1]
        v["red"], v["green"], v["blue"] = red, 0.5, 0.0
        PlyData([PlyElement.describe(v, "vertex")]).write(str(tmp_path / name))
        return tmp_path / name

    s = sf.load(write([0.0, 0.25, 0.5, 1.0], "f.ply"))
    np.testing.assert_allclose(s.colors[:, 0], [0.0, 0.25, 0.5, 1.0], atol=1e-7)
    with pytest.raises(sf.FileFormatError, match="colors"):
        sf.load(write([0.0, -3.0, 0.5, 1.0], "bad.ply"))
