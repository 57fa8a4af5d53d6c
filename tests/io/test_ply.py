"""PLY particle files: exact round trip, tolerant reading, clear errors, atomic writes."""

import numpy as np
import pytest

import surfels as sf


def f32(system):
    system.positions = system.positions.astype(np.float32).astype(np.float64)
    system.normals = system.normals.astype(np.float32).astype(np.float64)
    return system


@pytest.mark.parametrize("ascii", [False, True])
def test_round_trip_is_exact(tmp_path, ascii):
    s = sf.sphere(5.0)
    s.sizes[:10] = 2.5
    path = tmp_path / "s.ply"
    sf.save(s, path, ascii=ascii)
    back = sf.load(path)
    ref = s.positions.astype(np.float32)
    assert np.array_equal(back.positions, ref.astype(np.float64))
    assert np.array_equal(back.sizes, s.sizes.astype(np.float32))
    np.testing.assert_allclose(back.normals, s.normals, atol=1e-6)
    # a second round trip of float32 data is bit-exact
    sf.save(back, tmp_path / "t.ply")
    again = sf.load(tmp_path / "t.ply")
    assert np.array_equal(again.positions, back.positions)
    assert np.array_equal(again.normals, back.normals)


def test_binary_little_endian_header(tmp_path):
    sf.save(sf.plane(3, 3), tmp_path / "p.ply")
    head = (tmp_path / "p.ply").read_bytes()[:400]
    assert b"format binary_little_endian 1.0" in head
    for prop in (b"property float x", b"property float nx", b"property float size"):
        assert prop in head


def test_missing_size_and_normals(tmp_path):
    from plyfile import PlyData, PlyElement

    s = sf.sphere(6.0)
    v = np.array([tuple(p) for p in s.positions], dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    PlyData([PlyElement.describe(v, "vertex")]).write(str(tmp_path / "pts.ply"))
    back = sf.load(tmp_path / "pts.ply")
    assert np.all(back.sizes == 1.0)
    outward = np.einsum("ij,ij->i", back.normals, s.normals)
    assert outward.min() > 0.9  # estimated and oriented outward, consistently


def test_malformed_file_raises_and_is_left_untouched(tmp_path):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n")
    before = bad.read_bytes()
    with pytest.raises(sf.FileFormatError):
        sf.load(bad)
    assert bad.read_bytes() == before
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"\x00\x01garbage")
    with pytest.raises(sf.FileFormatError):
        sf.load(junk)
    with pytest.raises(sf.FileFormatError, match="no such file"):
        sf.load(tmp_path / "missing.ply")


def test_failed_write_keeps_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "keep.ply"
    sf.save(sf.plane(2, 2), path)
    before = path.read_bytes()
    import plyfile

    def boom(self, stream):
        raise RuntimeError("disk full")

    monkeypatch.setattr(plyfile.PlyData, "write", boom)
    with pytest.raises(RuntimeError):
        sf.save(sf.plane(4, 4), path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.ply"]


def test_written_files_get_the_usual_permissions(tmp_path):
    import os

    mask = os.umask(0o022)
    try:
        sf.save(sf.plane(2, 2), tmp_path / "m.ply")
    finally:
        os.umask(mask)
    assert (tmp_path / "m.ply").stat().st_mode & 0o777 == 0o644
