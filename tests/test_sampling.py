"""Mesh / point set -> particles, the file dispatch, `surfels sample` and the script hooks."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

import surfels
from surfels.errors import FileFormatError, ValidationError
from surfels.sampling import input_kind, mesh_particles, sample_points


def _check_sphere(s, radius, size, dist_tol, ang_tol):
    w = s.positions * s.scale
    r = np.linalg.norm(w, axis=1)
    assert np.abs(r - radius).max() < dist_tol
    ang = np.degrees(np.arccos(np.clip(np.sum(w / r[:, None] * s.normals, axis=1), -1, 1)))
    assert ang.max() < ang_tol
    d, _ = cKDTree(w).query(w, k=2)
    assert abs(np.median(d[:, 1]) / surfels.natural_spacing(size) - 1) < 0.1


def test_mesh_sphere_even_sampling_then_settling():
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=12.0)
    pos, nrm = mesh_particles(mesh, 1.0)
    a = surfels.rest_spacing(1.0)
    assert len(pos) == round(mesh.area / (np.sqrt(3) / 2 * a * a))   # the natural count
    s = surfels.sample_mesh(mesh, size=2.0, iterations=200)
    assert s.scale == 2.0 and np.all(s.sizes == 1)
    _check_sphere(s, 12.0, 2.0, 0.3, 5.0)


def test_mesh_torus_normals_outward(tmp_path):
    mesh = trimesh.creation.torus(10.0, 4.0, major_sections=96, minor_sections=48)
    mesh.export(tmp_path / "t.obj")
    s = surfels.sample_mesh(tmp_path / "t.obj", size=1.0, iterations=100)
    w = s.positions
    rho = np.hypot(w[:, 0], w[:, 1])
    q = rho - 10.0
    n = np.stack([q * w[:, 0] / rho, q * w[:, 1] / rho, w[:, 2]], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert np.abs(np.hypot(q, w[:, 2]) - 4.0).max() < 0.3
    assert np.degrees(np.arccos(np.clip(np.sum(n * s.normals, 1), -1, 1))).max() < 10


def test_inward_wound_mesh_is_fixed():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=8.0)
    mesh.invert()
    s = surfels.sample_mesh(mesh, size=1.0, iterations=0)
    assert np.all(np.sum(s.positions * s.normals, axis=1) > 0)


def test_point_sets():
    sph = surfels.sphere(8.0, size=0.5)
    s = sample_points(sph.positions, sph.normals, iterations=0)    # size estimated
    assert s.n == sph.n
    assert s.scale == pytest.approx(0.5, rel=0.15)
    thin = sample_points(sph.positions, sph.normals, size=1.0, iterations=0)
    assert 0.15 * sph.n < thin.n < 0.5 * sph.n                       # ~1/4 of the points
    with pytest.raises(ValidationError):
        sample_points(np.zeros((0, 3)))


@pytest.mark.parametrize("name, before, bound", [("bunny", 0.028, 0.005), ("cow", 0.055, 0.04)])
def test_estimated_normals_of_a_scan_step_along_the_sheet_not_across_it(name, before, bound):
    # Hoppe's tree weighted by normal agreement alone crosses a thin part (an ear) to the
    # sheet behind, whose normal is parallel: 2.9 % of 4,000 bunny points came out flipped
    pytest.importorskip("pymeshlab")
    from surfels import datasets
    from surfels.io import estimate_normals

    mesh = trimesh.load(datasets.scanned_mesh(name), force="mesh")
    pts, face = trimesh.sample.sample_surface_even(mesh, 4000, seed=1)
    flipped = np.mean(np.einsum("ij,ij->i", estimate_normals(pts, k=12), mesh.face_normals[face]) < 0)
    assert flipped < bound < before


def test_input_kind_and_dispatch(tmp_path):
    np.save(tmp_path / "v.npy", np.zeros((4, 4, 4)))
    trimesh.creation.box().export(tmp_path / "b.ply")
    surfels.save(surfels.sphere(3.0), tmp_path / "p.ply")
    (tmp_path / "p.xyz").write_text("0 0 0 0 0 1\n")
    (tmp_path / "x.docx").write_text("?")
    assert input_kind(tmp_path / "v.npy") == "volume"
    assert input_kind(tmp_path / "b.ply") == "mesh"
    assert input_kind(tmp_path / "p.ply") == "points"
    assert input_kind(tmp_path / "p.xyz") == "points"
    with pytest.raises(FileFormatError, match="cannot sample"):
        input_kind(tmp_path / "x.docx")
    with pytest.raises(FileFormatError, match="no such file"):
        input_kind(tmp_path / "nope.obj")
    with pytest.raises(ValidationError, match="constant"):
        surfels.sample_file(tmp_path / "v.npy")
    s = surfels.sample_file(tmp_path / "p.ply", iterations=0)
    assert s.n == surfels.sphere(3.0).n
    mixed = surfels.ParticleSystem(np.eye(3) * 5, np.eye(3), [1.0, 2.0, 3.0], scale=0.25)
    surfels.save(mixed, tmp_path / "m.ply")
    back = surfels.sample_file(tmp_path / "m.ply", iterations=0)   # sizes and scale kept
    np.testing.assert_allclose(back.sizes, [1, 2, 3])
    assert back.scale == pytest.approx(0.25)


def _ball_volume(path, radius=9.0):
    g = np.mgrid[:28, :28, :28].astype(np.float64) - 13.5
    r = np.sqrt((g ** 2).sum(0))
    np.save(path, 1.0 / (1.0 + np.exp(r - radius)))           # bright ball, 0.5 at r = radius


def test_cli_sample(tmp_path):
    from typer.testing import CliRunner

    from surfels.cli import app

    _ball_volume(tmp_path / "ball.npy")
    runner = CliRunner()
    res = runner.invoke(app, ["sample", str(tmp_path / "ball.npy"), str(tmp_path / "o.ply"),
                              "--size", "0.5", "--iterations", "20", "--iso", "0.5"])
    assert res.exit_code == 0, res.output
    s = surfels.load(tmp_path / "o.ply")
    assert s.scale == pytest.approx(0.5)
    r = np.linalg.norm(s.positions * s.scale - 13.5, axis=1)
    assert np.abs(r - 9).max() < 0.5
    res = runner.invoke(app, ["sample", str(tmp_path / "ball.npy"), str(tmp_path / "h.ply"),
                              "--hetero", "0.25", "-k", "20", "--iso", "0.5"])
    assert res.exit_code == 0, res.output
    h = surfels.load(tmp_path / "h.ply")
    assert h.n < s.n / 4
    res = runner.invoke(app, ["sample", str(tmp_path / "missing.nii"), str(tmp_path / "m.ply")])
    assert res.exit_code == 1 and "no such file" in res.output
    assert not (tmp_path / "m.ply").exists()


def test_script_volume_and_mesh_commands(tmp_path):
    from surfels.script.handlers.sampling import register_script_commands
    from surfels.session import Session

    _ball_volume(tmp_path / "ball.npy")
    trimesh.creation.icosphere(3, radius=5.0).export(tmp_path / "ico.obj")
    session = Session()
    session.run_string(f'VOLUME "{tmp_path / "ball.npy"}" s=1 1 0.2 10\n')
    vol = session.system
    assert vol.n > 10 and vol.sizes.min() == 1.0 and vol.sizes.max() > 1.0
    r = np.linalg.norm(vol.positions * vol.scale - 13.5, axis=1)
    assert r.mean() == pytest.approx(9.0, abs=1.0)
    register_script_commands()
    session.run_string(f'FOCUS 2\nMESH "{tmp_path / "ico.obj"}" s=0.5 5\n')
    m = session.systems[2]
    r = np.linalg.norm(m.positions * m.scale, axis=1)
    assert np.abs(r - 5.0).max() < 0.3 and m.scale == 0.5
    from surfels.errors import ScriptError

    with pytest.raises(ScriptError, match="no such file"):
        session.run_string(f'VOLUME "{tmp_path / "nope.npy"}" s=1 0 0 5\n')
    assert session.systems[2].n == m.n                       # left as it was


def test_scanned_bone_heterogeneous_keeps_the_surface_covered(tmp_path):
    """Issue 16 on a real scanned mesh: pymeshlab's bone, `surfels sample --hetero 0.25`."""
    pytest.importorskip("pymeshlab")
    from typer.testing import CliRunner

    from surfels import datasets
    from surfels.cli import app
    from surfels.coverage import coverage
    from surfels.hetero import touching_size_ratio

    path = datasets.scanned_mesh("bone")
    homo = surfels.sample_mesh(path, size=0.008, iterations=20)
    res = CliRunner().invoke(app, ["sample", path, str(tmp_path / "bone.ply"), "--size", "0.008",
                                   "--hetero", "0.25", "-k", "20"])
    assert res.exit_code == 0, res.output
    het = surfels.load(tmp_path / "bone.ply")
    c = coverage(homo, het)
    assert c.fraction >= 0.99
    assert c.max_centre_distance <= 0.5
    assert homo.n >= 2 * het.n                                 # README table: 3.98x
    assert het.sizes.max() > 2.5
    assert touching_size_ratio(het) <= 4.5                     # graded (3 at the merge)


def test_cli_sample_of_a_tiny_volume_refuses_and_leaves_the_output(tmp_path):
    """Hardening (issue 21, item 4): a 2x2x2 volume has no surface worth sampling."""
    from typer.testing import CliRunner

    from surfels.cli import app

    np.save(tmp_path / "tiny.npy", np.arange(8.0).reshape(2, 2, 2))
    out = tmp_path / "out.ply"
    surfels.save(surfels.sphere(3.0), out)
    before = out.read_bytes()
    res = CliRunner().invoke(app, ["sample", str(tmp_path / "tiny.npy"), str(out)])
    assert res.exit_code == 1
    assert "at least 4" in res.output and "Traceback" not in res.output
    assert out.read_bytes() == before
    with pytest.raises(ValidationError, match="smaller size"):
        surfels.sample_mesh(trimesh.creation.box((0.5, 0.5, 0.5)), size=1.0, iterations=0)


@pytest.mark.timeout(120)
def test_a_tiny_size_is_refused_up_front_naming_the_estimate_and_the_limit(tmp_path):
    """Issue 21: a tiny size on a volume or mesh allocated for minutes."""
    from surfels.volume import MAX_SAMPLED_PARTICLES, check_count

    _ball_volume(tmp_path / "ball.npy")
    with pytest.raises(ValidationError) as e:
        surfels.sample_volume(tmp_path / "ball.npy", size=1e-3, iso=0.5, iterations=0)
    msg = str(e.value)
    assert f"{MAX_SAMPLED_PARTICLES:,}" in msg and "0.001 voxels" in msg and "\n" not in msg
    # the estimate: a ball of radius 9 has area 4 pi 81 ~ 1018 voxels^2
    n = float(msg.split("needs about ")[1].split(" particles")[0])
    a = surfels.rest_spacing(1e-3)
    assert n == pytest.approx(4 * np.pi * 81 / (np.sqrt(3) / 2 * a * a), rel=0.05)
    # and it is the count sampling makes at a size it allows
    s = surfels.sample_volume(tmp_path / "ball.npy", size=1.0, iso=0.5, iterations=0)
    area = 4 * np.pi * 81
    assert s.n == pytest.approx(check_count(area, 1.0, "ball", "1"), rel=0.15)
    with pytest.raises(ValidationError, match=r"more than the limit of 5,000,000"):
        surfels.sample_mesh(trimesh.creation.icosphere(radius=12.0), size=1e-3, iterations=0)
    with pytest.raises(ValidationError, match=r"needs more than 1e308 particles"):
        check_count(1.0, 1e-300, "a surface", "1e-300")


def test_cli_sample_with_a_tiny_size_prints_one_line(tmp_path):
    from typer.testing import CliRunner

    from surfels.cli import app

    _ball_volume(tmp_path / "ball.npy")
    res = CliRunner().invoke(app, ["sample", str(tmp_path / "ball.npy"), str(tmp_path / "o.ply"),
                                   "--size", "0.0001", "--iso", "0.5", "--quiet"])
    assert res.exit_code == 1 and "Traceback" not in res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "limit of 5,000,000" in lines[0], res.output
    assert not (tmp_path / "o.ply").exists()


@pytest.mark.parametrize("line, col, words", [
    ('MESH "x.obj" hetero=0', 14, "the heterogeneous threshold"),
    ('MESH "x.obj" s=-1', 14, "particle size"),
])
def test_mesh_options_the_library_refuses_stop_the_script_when_it_is_parsed(line, col, words):
    from surfels.errors import ScriptError
    from surfels.script.handlers.sampling import register_script_commands
    from surfels.script.parser import parse

    register_script_commands()
    with pytest.raises(ScriptError, match=f":1:{col}: MESH: {words}"):
        parse(line)
