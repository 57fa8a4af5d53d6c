"""Files line up with other tools (issue 20 item 3): particle files in world units, morph
frames in the destination's units, output formats by extension, info on meshes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from plyfile import PlyData
from typer.testing import CliRunner

import surfels
from surfels.cli import EXIT_USAGE, app
from surfels.io.ply import WORLD, file_units
from surfels.system import R11

runner = CliRunner()


def _ok(args, cwd, monkeypatch):
    monkeypatch.chdir(cwd)
    r = runner.invoke(app, args)
    assert r.exit_code == 0, (r.exit_code, r.output)
    return r.stdout


def _ply_points(path) -> np.ndarray:
    v = PlyData.read(str(path))["vertex"].data
    return np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)


def test_sample_mesh_then_mesh_line_up_in_trimesh(tmp_path, monkeypatch):
    """surfels sample mesh.obj out.ply; surfels mesh out.ply out.obj: trimesh sees the
    source mesh, the particle file and the mesh with the same bounds, within one particle
    spacing (the acceptance check)."""
    size = 0.3
    src = trimesh.creation.capsule(height=4.0, radius=1.5)
    src.apply_translation([10.0, -4.0, 2.0])
    src.export(tmp_path / "capsule.obj")
    _ok(["sample", "capsule.obj", "out.ply", "--size", str(size), "-q"], tmp_path, monkeypatch)
    assert file_units(tmp_path / "out.ply") == (WORLD, pytest.approx(size))
    _ok(["mesh", "out.ply", "out.obj"], tmp_path, monkeypatch)
    spacing = R11 * size
    cloud = trimesh.load(tmp_path / "out.ply")
    mesh = trimesh.load(tmp_path / "out.obj")
    assert len(mesh.faces) > 0 and len(cloud.vertices) > 100
    np.testing.assert_allclose(cloud.bounds, src.bounds, atol=spacing)
    np.testing.assert_allclose(mesh.bounds, src.bounds, atol=spacing)
    np.testing.assert_allclose(mesh.bounds, cloud.bounds, atol=spacing)
    # the particles lie on the source's surface in its own coordinates: distance 1.5 from
    # the capsule's axis segment, z in -2..2 about the translated centre
    p = _ply_points(tmp_path / "out.ply") - [10.0, -4.0, 2.0]
    axis = np.column_stack([0 * p[:, 0], 0 * p[:, 0], np.clip(p[:, 2], -2.0, 2.0)])
    dist = np.abs(np.linalg.norm(p - axis, axis=1) - 1.5)
    assert dist.max() < 0.5 * spacing


def test_sampled_volume_file_is_in_the_volumes_world_coordinates(tmp_path, monkeypatch):
    """A ball of radius 10 voxels sampled at spacing 0.5: plyfile reads points at the
    world radius 5 about the world centre, whatever the model units are."""
    n, centre, radius = 32, 15.5, 10.0
    ijk = np.mgrid[:n, :n, :n]
    np.save(tmp_path / "ball.npy", (np.linalg.norm(ijk - centre, axis=0) < radius).astype(float))
    _ok(["sample", "ball.npy", "ball.ply", "--spacing", "0.5", "--iso", "0.5", "-q"], tmp_path,
        monkeypatch)
    world = _ply_points(tmp_path / "ball.ply")
    r = np.linalg.norm(world - 0.5 * centre, axis=1)
    assert abs(np.median(r) - 0.5 * radius) < 0.25 and r.max() - r.min() < 1.0
    system = surfels.load(tmp_path / "ball.ply")
    assert system.scale == pytest.approx(0.5) and np.allclose(system.sizes.min(), 1.0)
    np.testing.assert_allclose(system.positions * system.scale, world, rtol=1e-6, atol=1e-5)


def test_morph_frames_are_in_the_destinations_units(tmp_path, monkeypatch):
    """SOURCE at scale 0.5 into DESTINATION at scale 4: every frame carries the
    destination's scale, so final.ply's world size is the destination's (it was 8x too
    small with the source's scale)."""
    a = surfels.sphere(3.0)
    a.scale = 0.5
    surfels.save(a, tmp_path / "src.ply")
    b = surfels.sphere(3.3)
    b.scale = 4.0
    surfels.save(b, tmp_path / "dst.ply")
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, ["morph", "src.ply", "dst.ply", "--out", "mo", "--every", "10",
                            "--max-iterations", "20", "-q"])
    assert r.exit_code in (0, 3), r.output
    frames = sorted((tmp_path / "mo").glob("*.ply"))
    assert len(frames) >= 3
    for f in frames:
        assert file_units(f) == (WORLD, 4.0), f
    final = _ply_points(tmp_path / "mo" / "final.ply")
    dst = _ply_points(tmp_path / "dst.ply")
    r_final = np.linalg.norm(final - final.mean(0), axis=1).mean()
    r_dst = np.linalg.norm(dst - dst.mean(0), axis=1).mean()
    assert r_final == pytest.approx(r_dst, rel=0.2)


@pytest.mark.parametrize("out", ["x.obj", "x.stl", "x.OBJ"])
def test_sample_into_a_mesh_format_is_an_error_naming_ply(tmp_path, monkeypatch, out):
    trimesh.creation.capsule(height=4.0, radius=1.5).export(tmp_path / "capsule.obj")
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, ["sample", "capsule.obj", out, "-q"])
    assert r.exit_code == EXIT_USAGE, r.output
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and ".ply" in err[0] and "surfels mesh" in err[0], err
    assert not (tmp_path / out).exists()


def _field(out: str, name: str) -> str:
    return next(ln.split(":", 1)[1].strip() for ln in out.splitlines()
                if ln.startswith(name + ":"))


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".off", ".ply"])
def test_info_on_a_closed_mesh_prints_mesh_facts(tmp_path, monkeypatch, suffix):
    torus = trimesh.creation.torus(major_radius=3.0, minor_radius=1.0)
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    sphere.apply_translation([10.0, 0, 0])
    both = trimesh.util.concatenate([torus, sphere])
    both.export(tmp_path / f"m{suffix}")
    out = _ok(["info", f"m{suffix}"], tmp_path, monkeypatch)
    assert "a triangle mesh" in out.splitlines()[0] and "particles" not in out
    assert int(_field(out, "vertices")) == len(both.vertices)
    assert int(_field(out, "faces")) == len(both.faces)
    assert _field(out, "bodies") == "2 (2 closed)"
    assert _field(out, "closed").startswith("yes")
    assert _field(out, "genus (closed bodies, largest first)").split() == ["1", "0"]
    lo, hi = both.bounds
    for axis, a, b in zip("xyz", lo, hi):
        got = [float(t) for t in _field(out, axis).split(" .. ")]
        assert got == pytest.approx([a, b], abs=1e-4)


def test_info_on_an_open_mesh_says_so_and_prints_no_genus(tmp_path, monkeypatch):
    box = trimesh.creation.box()
    box.update_faces(np.arange(len(box.faces)) >= 2)  # one square side taken away
    box.export(tmp_path / "open.obj")
    out = _ok(["info", "open.obj"], tmp_path, monkeypatch)
    assert _field(out, "faces") == "10" and _field(out, "bodies") == "1 (0 closed)"
    assert _field(out, "closed").startswith("no (4 boundary edges in 1 loops")
    assert _field(out, "genus (closed bodies, largest first)") == "-"


def test_info_on_a_particle_file_prints_world_units_for_both_layouts(tmp_path, monkeypatch):
    s = surfels.sphere(3.0, 0.5, (1, 2, 3))
    s.scale = 2.0
    surfels.save(s, tmp_path / "new.ply")
    rows = "\n".join(" ".join(f"{x:.9g}" for x in row)
                     for row in np.column_stack([s.positions, s.normals, s.sizes]))
    props = "".join(f"property float {k}\n" for k in ("x", "y", "z", "nx", "ny", "nz", "size"))
    (tmp_path / "old.ply").write_text(  # as surfels wrote it before: model units
        f"ply\nformat ascii 1.0\ncomment surfels scale 2.0\nelement vertex {s.n}\n{props}"
        f"end_header\n{rows}\n")
    for name, layout in (("new.ply", "world"), ("old.ply", "model (the old layout")):
        out = _ok(["info", name], tmp_path, monkeypatch)
        assert out.splitlines()[0] == f"{name}: {s.n} particles (particle file)"
        assert _field(out, "units").startswith(layout) and "scale 2" in _field(out, "units")
        assert _field(out, "sizes").startswith("1 .. 1")  # 0.5 model x scale 2
        lo, hi = (s.positions * 2.0).min(0), (s.positions * 2.0).max(0)
        for axis, a, b in zip("xyz", lo, hi):
            got = [float(t) for t in _field(out, axis).split(" .. ")]
            assert got == pytest.approx([a, b], abs=1e-4)


def test_info_on_a_volume_says_which_level_and_side_sample_takes(tmp_path, monkeypatch):
    g = np.mgrid[:20, :24, :28].astype(np.float64)
    mask = (np.sqrt(((g - 10.0) ** 2).sum(0)) < 6).astype(np.uint8)   # a 0/1 ball
    np.save(tmp_path / "ball.npy", mask)
    np.save(tmp_path / "flat.npy", np.zeros((4, 4, 4)))
    (tmp_path / "v.raw").write_bytes(bytes(64))
    out = _ok(["info", "ball.npy"], tmp_path, monkeypatch)
    assert out.splitlines()[0] == "ball.npy: a volume, 20 x 24 x 28 voxels"
    assert _field(out, "values").startswith("0 .. 1")
    level = _field(out, "level surfels sample takes")
    assert level.startswith("0.5 (--iso); object: the high side") and "--inside low" in level
    assert [float(t) for t in _field(out, "z").split(" .. ")] == [0.0, 27.0]
    assert "no surface" in _field(_ok(["info", "flat.npy"], tmp_path, monkeypatch), "level")
    r = runner.invoke(app, ["info", "v.raw"])
    assert r.exit_code == 1
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and "raw voxels need their shape" in err[0]
    # --inside turns the object inside out: every normal the other way
    _ok(["sample", "ball.npy", "a.ply", "-q", "-k", "0"], tmp_path, monkeypatch)
    _ok(["sample", "ball.npy", "b.ply", "-q", "-k", "0", "--inside", "low"], tmp_path, monkeypatch)
    a, b = surfels.load(tmp_path / "a.ply"), surfels.load(tmp_path / "b.ply")
    out_a = np.einsum("ij,ij->i", a.normals, a.positions - a.positions.mean(0))
    out_b = np.einsum("ij,ij->i", b.normals, b.positions - b.positions.mean(0))
    assert np.all(out_a > 0) and np.all(out_b < 0)


def test_sample_largest_closes_a_cut_volume_and_is_refused_for_a_mesh(tmp_path, monkeypatch):
    g = np.mgrid[:24, :24, :24].astype(np.float64)
    ball = 9.0 - np.sqrt((g[0] - 4.0) ** 2 + (g[1] - 12.0) ** 2 + (g[2] - 12.0) ** 2)
    np.save(tmp_path / "cut.npy", ball)                 # a ball cut open by the x = 0 face
    _ok(["sample", "cut.npy", "open.ply", "--iso", "0", "-k", "0", "-q"], tmp_path, monkeypatch)
    _ok(["sample", "cut.npy", "closed.ply", "--iso", "0", "-k", "0", "-q", "--largest"],
        tmp_path, monkeypatch)
    open_x, closed_x = (_ply_points(tmp_path / f)[:, 0] for f in ("open.ply", "closed.ply"))
    assert open_x.min() >= 0.0 and closed_x.min() < 0.0     # the cut gets its cap
    trimesh.creation.icosphere().export(tmp_path / "ball.obj")
    r = runner.invoke(app, ["sample", "ball.obj", "b.ply", "--largest", "-q"])
    assert r.exit_code == EXIT_USAGE and "--largest" in r.output, r.output
    assert not (tmp_path / "b.ply").exists()


def test_mesh_and_morph_refuse_a_mesh_or_a_volume_in_one_line_naming_sample(tmp_path, monkeypatch):
    # a triangle-mesh PLY was read as 85k size-1 particles: `surfels mesh` of a range scan
    # ran for 6 minutes, `morph` failed on the pair-list limit
    box = trimesh.creation.box(extents=(20.0, 20.0, 20.0))
    box.export(tmp_path / "box.ply")
    box.export(tmp_path / "box.obj")
    np.savetxt(tmp_path / "pts.xyz", box.vertices)
    np.save(tmp_path / "v.npy", np.zeros((4, 4, 4)))
    monkeypatch.chdir(tmp_path)
    for args, name in ((["mesh", "box.ply", "out.obj"], "box.ply"),
                       (["morph", "sphere:radius=5", "box.ply", "--out", "f", "-q"], "box.ply"),
                       (["morph", "box.obj", "sphere:radius=5", "--out", "f", "-q"], "box.obj"),
                       (["morph", "sphere:radius=5", "pts.xyz", "--out", "f", "-q"], "pts.xyz"),
                       (["morph", "v.npy", "sphere:radius=5", "--out", "f", "-q"], "v.npy")):
        r = runner.invoke(app, args)
        assert r.exit_code == 1, (args, r.output)
        err = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(err) == 1 and "not a particle file" in err[0], (args, err)
        assert f"surfels sample {name} OUT.ply" in err[0], (args, err)
    assert not (tmp_path / "out.obj").exists() and not (tmp_path / "f").exists()
    with pytest.raises(surfels.errors.FileFormatError, match="a triangle mesh"):
        surfels.load(tmp_path / "box.ply")
    # a script's LOAD samples a PLY with faces as it samples an OBJ
    from surfels.session import run_script

    (tmp_path / "load.sf").write_text('LOAD "box.ply"\n')
    ses = run_script(tmp_path / "load.sf")
    assert ses.systems[ses.focus].n > 100


def test_a_4d_series_is_sampled_by_its_frame_and_info_says_it_is_one(tmp_path, monkeypatch):
    g = np.mgrid[:16, :16, :16].astype(np.float64) - 7.5
    r = np.sqrt((g ** 2).sum(0))
    np.save(tmp_path / "series.npy", np.stack([(r < k).astype(np.uint8) for k in (4, 6)], -1))
    out = _ok(["info", "series.npy"], tmp_path, monkeypatch)
    assert "a series of 2 volumes, the figures below of frame 0" in out.splitlines()[0]
    _ok(["sample", "series.npy", "one.ply", "-q", "-k", "0", "--frame", "1"], tmp_path, monkeypatch)
    s = surfels.load(tmp_path / "one.ply")
    assert abs(np.median(np.linalg.norm(s.positions * s.scale - 7.5, axis=1)) - 6.0) < 0.5
    r1 = runner.invoke(app, ["sample", "series.npy", "two.ply", "-q"])
    err = [ln for ln in r1.stderr.splitlines() if ln.strip()]
    assert r1.exit_code == 1 and len(err) == 1 and "--frame N" in err[0]
    trimesh.creation.box().export(tmp_path / "box.obj")
    assert runner.invoke(app, ["sample", "box.obj", "b.ply", "--frame", "1"]).exit_code == EXIT_USAGE


def test_mesh_and_sample_refuse_to_write_over_their_input(tmp_path, monkeypatch):
    """surfels mesh a.ply a.ply wrote a mesh over its particle file (the fuzz run found it):
    OUTPUT naming INPUT, by another spelling or a link, is refused and the file is kept."""
    monkeypatch.chdir(tmp_path)
    surfels.save(surfels.sphere(5.0), "a.ply")
    (tmp_path / "link.ply").symlink_to(tmp_path / "a.ply")
    before = (tmp_path / "a.ply").read_bytes()
    for args in (["mesh", "a.ply", "a.ply"], ["mesh", "a.ply", "./a.ply"],
                 ["sample", "a.ply", "link.ply", "-q"], ["sample", "a.ply", "a.ply", "-q"]):
        r = runner.invoke(app, args)
        assert r.exit_code == 1, (args, r.exit_code, r.output)
        assert "is the input" in r.stderr and "name another OUTPUT" in r.stderr, r.stderr
        assert (tmp_path / "a.ply").read_bytes() == before, args
    _ok(["mesh", "a.ply", "a.obj"], tmp_path, monkeypatch)     # another file is written
    assert surfels.load(tmp_path / "a.ply").n == surfels.sphere(5.0).n
