"""Meshes carry the particles' colors: ``surfels mesh`` writes vertex colors to PLY and OBJ
that trimesh and plyfile read back (issue 23)."""

import numpy as np
import pytest
from typer.testing import CliRunner

import surfels as sf
from surfels.cli import app
from surfels.mesh import load_mesh
from surfels.mesh.triangulate import triangulate


def two_tone_sphere():
    s = sf.sphere(5.0)
    s.set_colors(np.where(s.positions[:, 2:3] > 0, [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]))
    return s


def test_triangulated_vertices_take_their_particles_colors():
    s = two_tone_sphere()
    m = triangulate(s)
    np.testing.assert_array_equal(m.vertex_colors, s.colors[m.particle_index])
    assert triangulate(sf.sphere(5.0)).vertex_colors is None


@pytest.mark.parametrize("ext", ["ply", "obj"])
def test_surfels_mesh_writes_vertex_colors(tmp_path, ext):
    import trimesh

    s = two_tone_sphere()
    sf.save(s, tmp_path / "p.ply")
    out = tmp_path / f"m.{ext}"
    res = CliRunner().invoke(app, ["mesh", str(tmp_path / "p.ply"), str(out)])
    assert res.exit_code == 0, res.output
    tm = trimesh.load(out, process=False)
    assert tm.visual.kind == "vertex"
    rgb = np.asarray(tm.visual.vertex_colors)[:, :3]
    up = tm.vertices[:, 2] > 0
    assert np.all(rgb[up] == [255, 0, 0]) and np.all(rgb[~up] == [0, 0, 255])
    if ext == "ply":
        import plyfile

        v = plyfile.PlyData.read(str(out))["vertex"].data
        assert v.dtype["red"] == np.uint8
        np.testing.assert_array_equal(np.stack([v["red"], v["green"], v["blue"]], 1), rgb)
    back = load_mesh(out)
    np.testing.assert_array_equal(np.rint(back.vertex_colors * 255), rgb)
