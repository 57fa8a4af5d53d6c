"""Mesh validation and export to OBJ / PLY / STL / OFF (atomic, format by extension)."""

from __future__ import annotations

import numpy as np
import pytest

import surfels
from surfels.errors import FileFormatError, ValidationError
from surfels.mesh import Mesh, load_mesh, mesh_quality, save_mesh, triangulate


@pytest.fixture(scope="module")
def sphere_mesh():
    return triangulate(surfels.sphere(8.0))


@pytest.mark.parametrize("ext", [".obj", ".ply", ".stl", ".off"])
def test_round_trip_keeps_geometry_and_topology(tmp_path, sphere_mesh, ext):
    path = tmp_path / f"m{ext}"
    assert save_mesh(sphere_mesh, path) == path
    back = load_mesh(path)
    assert back.n_faces == sphere_mesh.n_faces and back.n_vertices == sphere_mesh.n_vertices
    # same faces once vertices are matched by position (STL stores float32)
    from scipy.spatial import cKDTree

    d, idx = cKDTree(sphere_mesh.vertices).query(back.vertices)
    assert d.max() < 1e-4
    faces = {tuple(np.roll(f, -np.argmin(f))) for f in idx[back.faces].tolist()}
    assert faces == {tuple(np.roll(f, -np.argmin(f))) for f in sphere_mesh.faces.tolist()}
    q = mesh_quality(back)
    assert q.watertight and q.consistently_oriented and q.outward and q.euler == 2
    assert not list(tmp_path.glob(".*"))  # no temporary file left


def test_obj_and_ply_carry_the_particle_normals(tmp_path, sphere_mesh):
    save_mesh(sphere_mesh, tmp_path / "m.obj")
    text = (tmp_path / "m.obj").read_text()
    assert text.count("\nvn ") == sphere_mesh.n_vertices
    save_mesh(sphere_mesh, tmp_path / "m.ply")
    from plyfile import PlyData

    vert = PlyData.read(str(tmp_path / "m.ply"))["vertex"]
    nrm = np.stack([vert["nx"], vert["ny"], vert["nz"]], axis=1)
    np.testing.assert_allclose(nrm, sphere_mesh.vertex_normals, atol=1e-6)


def test_world_units_follow_the_system_scale(tmp_path):
    s = surfels.sphere(6.0)
    s.scale = 0.5
    m = triangulate(s)
    assert m.scale == 0.5
    save_mesh(m, tmp_path / "w.off")
    save_mesh(m, tmp_path / "m.off", world=False)
    np.testing.assert_allclose(load_mesh(tmp_path / "w.off").vertices, 0.5 * m.vertices,
                               atol=1e-6)
    np.testing.assert_allclose(load_mesh(tmp_path / "m.off").vertices, m.vertices, atol=1e-6)


def test_bad_extension_or_folder_leaves_nothing(tmp_path, sphere_mesh):
    target = tmp_path / "keep.obj"
    target.write_text("old")
    with pytest.raises(ValidationError, match="use one of"):
        save_mesh(sphere_mesh, tmp_path / "m.xyz")
    with pytest.raises(surfels.SurfelsError):
        save_mesh(sphere_mesh, tmp_path / "missing" / "m.obj")
    with pytest.raises(ValidationError):
        save_mesh("not a mesh", target)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.obj"]


def test_failed_write_keeps_the_old_file(tmp_path, sphere_mesh, monkeypatch):
    target = tmp_path / "m.stl"
    target.write_bytes(b"previous")

    def boom(self, data):
        raise OSError("disk full")

    monkeypatch.setattr(type(target), "write_bytes", boom)
    with pytest.raises(OSError):
        save_mesh(sphere_mesh, target)
    monkeypatch.undo()
    assert target.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.stl"]


def test_mesh_validation():
    v = np.zeros((3, 3))
    with pytest.raises(ValidationError):
        Mesh(np.zeros((3, 2)), [[0, 1, 2]])
    with pytest.raises(ValidationError):
        Mesh(v, [[0, 1, 3]])
    with pytest.raises(ValidationError):
        Mesh(v, [[0, 1]])
    with pytest.raises(ValidationError):
        Mesh(v, [[0, 1, 2.5]])
    with pytest.raises(ValidationError):
        Mesh([[0, 0, np.nan]] * 3, [[0, 1, 2]])
    with pytest.raises(ValidationError):
        Mesh(v, [[0, 1, 2]], vertex_normals=np.zeros((2, 3)))
    with pytest.raises(ValidationError):
        Mesh(v, [[0, 1, 2]], scale=0.0)
    with pytest.raises(FileFormatError):
        load_mesh("/nonexistent/file.obj")
