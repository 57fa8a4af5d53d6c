"""Mesh and point-set readers."""

import numpy as np
import pytest
import trimesh

from surfels.errors import FileFormatError
from surfels.io.meshes import ply_has_faces, read_mesh, read_points


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".stl", ".off"])
def test_mesh_formats(tmp_path, suffix):
    box = trimesh.creation.box(extents=(1, 2, 3))
    path = tmp_path / f"box{suffix}"
    box.export(path)
    m = read_mesh(path)
    assert len(m.faces) == 12
    assert m.area == pytest.approx(box.area)
    np.testing.assert_allclose(m.bounds, box.bounds, atol=1e-6)
    if suffix == ".ply":
        assert ply_has_faces(path)


def test_mesh_errors(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        read_mesh(tmp_path / "nope.obj")
    (tmp_path / "junk.stl").write_bytes(b"\x01\x02junk" * 3)
    with pytest.raises(FileFormatError):
        read_mesh(tmp_path / "junk.stl")
    (tmp_path / "pts.obj").write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(FileFormatError, match="no triangles"):
        read_mesh(tmp_path / "pts.obj")


def test_xyz_with_and_without_normals(tmp_path):
    rng = np.random.default_rng(1)
    p = rng.normal(size=(200, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    np.savetxt(tmp_path / "s6.xyz", np.hstack([p, 2 * p]))
    pos, nrm = read_points(tmp_path / "s6.xyz")
    np.testing.assert_allclose(pos, p)
    np.testing.assert_allclose(nrm, p)                # normalized
    np.savetxt(tmp_path / "s3.xyz", p, header="a unit sphere")
    pos, nrm = read_points(tmp_path / "s3.xyz")
    # estimated normals are radial and consistently oriented
    dots = np.sum(nrm * p, axis=1)
    assert np.all(np.abs(dots) > 0.9)
    assert np.all(dots > 0) or np.all(dots < 0)


def test_points_ply_and_errors(tmp_path):
    import surfels

    s = surfels.sphere(5.0)
    surfels.save(s, tmp_path / "p.ply")
    assert not ply_has_faces(tmp_path / "p.ply")
    pos, nrm = read_points(tmp_path / "p.ply")
    np.testing.assert_allclose(pos, s.positions, atol=1e-5)
    (tmp_path / "bad.xyz").write_text("1 2 3\n4 5\n")
    with pytest.raises(FileFormatError, match=":2: expected 3"):
        read_points(tmp_path / "bad.xyz")
    (tmp_path / "nan.xyz").write_text("1 2 nan\n")
    with pytest.raises(FileFormatError, match="NaN"):
        read_points(tmp_path / "nan.xyz")
    (tmp_path / "empty.xyz").write_text("# nothing\n")
    with pytest.raises(FileFormatError, match="no points"):
        read_points(tmp_path / "empty.xyz")
    with pytest.raises(FileFormatError, match="no such file"):
        read_points(tmp_path / "nope.xyz")
