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


# ---------------------------------------------------------------- world units (issue 20.3)
def _scaled_sphere(scale=0.5):
    s = sf.sphere(5.0)
    s.sizes[:10] = 2.5
    s.positions += (3.0, -2.0, 7.0)
    s.scale = scale
    return s


@pytest.mark.parametrize("ascii", [False, True])
def test_file_holds_world_units_and_the_scale(tmp_path, ascii):
    """Another tool (plyfile, trimesh) sees positions and sizes x scale; the header keeps
    the scale; surfels reads the model units back."""
    import trimesh
    from plyfile import PlyData

    s = _scaled_sphere(0.37)
    path = sf.save(s, tmp_path / "w.ply", ascii=ascii)
    data = PlyData.read(str(path))
    v = data["vertex"].data
    world = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    np.testing.assert_allclose(world, s.positions * 0.37, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(v["size"], s.sizes * 0.37, rtol=1e-6)
    assert "surfels units world scale 0.37" in data.comments
    cloud = trimesh.load(str(path))
    np.testing.assert_allclose(cloud.bounds, [world.min(0), world.max(0)], atol=1e-5)
    back = sf.load(path)
    assert back.scale == 0.37
    np.testing.assert_allclose(back.positions, s.positions, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(back.sizes, s.sizes, rtol=1e-6)
    np.testing.assert_allclose(back.normals, s.normals, atol=1e-6)
    # the second round trip of what was read is bit-exact (no drift through files)
    sf.save(back, tmp_path / "again.ply", ascii=ascii)
    again = sf.load(tmp_path / "again.ply")
    assert np.array_equal(again.positions, back.positions)
    assert np.array_equal(again.sizes, back.sizes) and again.scale == back.scale


def _write_old_layout(system, path, scale_comment=True):
    """A particle file as surfels wrote it before issue 20: model units, the scale in a
    'surfels scale S' comment only when it was not 1."""
    from plyfile import PlyData, PlyElement

    names = ("x", "y", "z", "nx", "ny", "nz", "size")
    v = np.empty(system.n, dtype=[(k, "<f4") for k in names])
    cols = np.column_stack([system.positions, system.normals, system.sizes])
    for k, col in zip(names, cols.T):
        v[k] = col
    comments = [f"surfels scale {system.scale!r}"] if scale_comment and system.scale != 1 else []
    PlyData([PlyElement.describe(v, "vertex")], byte_order="<", comments=comments).write(str(path))


def test_old_layout_files_load_as_the_same_system(tmp_path):
    s = _scaled_sphere(0.25)
    _write_old_layout(s, tmp_path / "old.ply")
    old = sf.load(tmp_path / "old.ply")
    sf.save(s, tmp_path / "new.ply")
    new = sf.load(tmp_path / "new.ply")
    assert old.scale == new.scale == 0.25
    for a, b in ((old.positions, s.positions), (new.positions, s.positions),
                 (old.sizes, s.sizes), (new.sizes, s.sizes), (old.normals, new.normals)):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-5)
    # an old file re-saved is a new-layout file of the same system
    sf.save(old, tmp_path / "resaved.ply")
    from surfels.io.ply import MODEL, WORLD, file_units

    assert file_units(tmp_path / "old.ply") == (MODEL, 0.25)
    assert file_units(tmp_path / "resaved.ply") == (WORLD, 0.25)
    np.testing.assert_allclose(sf.load(tmp_path / "resaved.ply").positions, s.positions,
                               rtol=1e-6, atol=1e-5)


def test_a_file_without_surfels_comment_is_taken_in_its_own_units(tmp_path):
    from surfels.io.ply import FOREIGN, file_units

    s = _scaled_sphere(1.0)
    _write_old_layout(s, tmp_path / "other.ply", scale_comment=False)
    back = sf.load(tmp_path / "other.ply")
    assert back.scale == 1.0 and file_units(tmp_path / "other.ply") == (FOREIGN, 1.0)
    np.testing.assert_allclose(back.positions, s.positions, rtol=1e-6, atol=1e-5)


@pytest.mark.parametrize("bad", ["0", "-1", "nan", "inf", "x", ""])
def test_world_layout_with_a_bad_scale_is_refused(tmp_path, bad):
    path = tmp_path / "bad.ply"
    sf.save(sf.plane(3, 3), path)
    raw = path.read_bytes().replace(b"scale 1.0\n", f"scale {bad}\n".encode().replace(b"  ", b" "))
    path.write_bytes(raw)
    with pytest.raises(sf.FileFormatError, match="scale > 0"):
        sf.load(path)


def test_world_values_beyond_float32_are_refused_before_writing(tmp_path):
    s = sf.plane(3, 3)
    s.scale = 1e39                        # 1e39 x positions of a few units: beyond float32
    with pytest.raises(sf.ValidationError, match="float32"):
        sf.save(s, tmp_path / "big.ply")
    s.scale = 1e-40                       # sizes x 1e-40: below float32's smallest normal
    with pytest.raises(sf.ValidationError, match="float32"):
        sf.save(s, tmp_path / "tiny.ply")
    assert not list(tmp_path.iterdir())


def test_read_points_gives_world_units_for_both_layouts(tmp_path):
    from surfels.io.meshes import read_points

    s = _scaled_sphere(0.5)
    sf.save(s, tmp_path / "new.ply")
    _write_old_layout(s, tmp_path / "old.ply")
    for name in ("new.ply", "old.ply"):
        pos, nrm = read_points(tmp_path / name)
        np.testing.assert_allclose(pos, s.positions * 0.5, rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(nrm, s.normals, atol=1e-6)
