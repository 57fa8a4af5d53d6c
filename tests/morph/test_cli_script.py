"""`surfels morph` and the script commands of the morph (Appendix A 3, 4a-e, 9a, 12a-b)."""

import numpy as np
import pytest
from typer.testing import CliRunner

import surfels
from surfels.cli import app
from surfels.errors import ValidationError
from surfels.morph.specs import parse_shape


def test_shape_specs():
    s, surf = parse_shape("sphere:radius=5,center=-8/0/0+sphere:radius=5,center=8/0/0")
    assert np.isclose(s.positions[:, 0].min(), -13, atol=0.1)
    assert np.allclose(surf.distance(s.positions), 0, atol=1e-6)
    t, _ = parse_shape("torus:major=6,minor=2")
    assert t.n > 100
    p, surf = parse_shape("plane:nx=4,ny=3")
    assert p.n == 12 and surf is None
    for bad in ("cube:x=1", "sphere:radius=abc", "torus:major=5", "sphere:radius=2,center=1/2",
                "nothere.ply"):
        with pytest.raises(ValidationError):
            parse_shape(bad)


def test_cli_morph_writes_frames_and_final(tmp_path):
    out = tmp_path / "run"
    r = CliRunner().invoke(app, ["morph", "sphere:radius=4", "torus:major=4,minor=1.6",
                                 "--out", str(out), "--every", "50", "--max-iterations", "200"])
    # 200 iterations are too few to converge: frames and final are written, exit status 3
    assert r.exit_code == 3 and "not converged" in r.output, r.output
    names = sorted(p.name for p in out.iterdir())
    assert names[0] == "final.ply" and "frame_0000.ply" in names and "frame_0004.ply" in names
    assert "iterations" in r.output
    src_file = tmp_path / "src.ply"
    surfels.save(surfels.sphere(3.0), src_file)
    r = CliRunner().invoke(app, ["morph", str(src_file), "sphere:radius=3.5", "--out",
                                 str(tmp_path / "b"), "--max-iterations", "30"])
    assert r.exit_code == 3, r.output
    assert (tmp_path / "b" / "final.ply").exists()


def test_cli_morph_says_when_a_slow_start_holds_its_epsilon_back(tmp_path):
    r = CliRunner().invoke(app, ["morph", "sphere:radius=4", "sphere:radius=9", "--out",
                                 str(tmp_path / "f"), "--max-iterations", "5", "-e", "0.05"])
    assert r.exit_code == 3, r.output
    assert "note: a growing morph starts at eps 0.01 and goes on at --epsilon 0.05" in r.stderr
    r = CliRunner().invoke(app, ["morph", "sphere:radius=4", "sphere:radius=5", "--out",
                                 str(tmp_path / "g"), "--max-iterations", "5", "-e", "0.05"])
    assert "note:" not in r.stderr


def test_cli_morph_bad_spec_fails_cleanly(tmp_path):
    r = CliRunner().invoke(app, ["morph", "sphere:radius=4", "cube:x=1", "--out", str(tmp_path)])
    assert r.exit_code == 1
    assert "unknown shape" in r.output
    assert list(tmp_path.iterdir()) == []


def test_script_morph_writes_base_frames(tmp_path):
    s = surfels.Session()
    s.base_dir = tmp_path
    s.run_string("""
MAKE_SPHERE 0 0 0 s=1 RADIUS_EQUAL 5
FOCUS 2
MAKE_TORUS 5 2.2 0 0 0 s=1
FOCUS 1
CORRESPOND MOPS_BOTH
CORRESPOND PARAMETERS MOPS_MACRO EIGEN
INTERPOLATION GROW MOPS_ON
CORRESPOND SEED 0 5
COMPUTE CORRESPONDENCE
MORPH "m" 100
""")
    frames = sorted(tmp_path.glob("m_*.ply"))
    assert frames[0].name == "m_0000.ply" and len(frames) >= 3
    final = surfels.load(frames[-1])
    assert np.allclose(final.positions, s.systems[1].positions, atol=1e-4)
    assert abs(s.systems[1].n - s.systems[2].n) <= 0.05 * s.systems[2].n
    run = s.morph_run.morph
    assert run.correspondence.seeds[0].source == 0 and run.correspondence.seeds[0].destination == 5


def test_script_morph_n_steps_and_errors(tmp_path):
    s = surfels.Session()
    s.run_string("MAKE_SPHERE 0 0 0 s=1 RADIUS_EQUAL 3\nFOCUS 2\nMAKE_SPHERE 20 0 0 s=1 RADIUS_EQUAL 3\nFOCUS 1\n"
                 "CORRESPOND MOPS_MACRO\nMORPH 50")
    # macro only: rigid motion 50 / macro_frames of the way
    frac = 50 / surfels.MorphParams().macro_frames
    assert np.allclose(s.systems[1].centroid, [20.0 * frac, 0, 0], atol=0.5)
    s2 = surfels.Session()
    with pytest.raises(surfels.SurfelsError):
        s2.run_string("MAKE_SPHERE 0 0 0 s=1 RADIUS_EQUAL 3\nMORPH 10")


def test_script_morph_frames_are_in_the_destinations_units_as_the_clis(tmp_path):
    # system 1 at scale 2, system 2 (a sphere of radius 8 model units) at scale 0.05: the
    # morphed system 1 had kept scale 2 and spanned 16 world units instead of 0.4
    a, b = surfels.sphere(5.0), surfels.sphere(8.0)
    a.scale, b.scale = 2.0, 0.05
    surfels.save(a, tmp_path / "a.ply")
    surfels.save(b, tmp_path / "b.ply")
    s = surfels.Session()
    s.base_dir = tmp_path
    s.run_string('LOAD "a.ply"\nFOCUS 2\nLOAD "b.ply"\nFOCUS 1\nMORPH "f/m" 3000')
    out = s.systems[1]
    assert out.scale == pytest.approx(0.05)
    radius = np.linalg.norm(out.positions - out.centroid, axis=1).mean() * out.scale
    assert radius == pytest.approx(8.0 * 0.05, rel=0.1)


def test_script_morph_n_prints_a_summary_and_morph_base_creates_its_folder(tmp_path):
    s = surfels.Session()
    out = []
    s.echo = out.append
    s.run_string("MAKE_SPHERE 0 0 0 s=1 RADIUS_EQUAL 3\nFOCUS 2\nMAKE_SPHERE 0 0 0 s=1 RADIUS_EQUAL 3.5\n"
                 "FOCUS 1\nMORPH 20")
    assert any(line.startswith("morph: 20 iterations") and "residual" in line for line in out), out
    base = tmp_path / "new" / "deeper" / "m"
    s.run_string(f'MORPH "{base}" 50')
    assert (tmp_path / "new" / "deeper" / "m_0000.ply").exists()
