"""TRIANGULATE and SAVE "x.obj" from a script."""

import trimesh

import surfels as sf


def test_triangulate_and_save_obj(tmp_path, capsys):
    s = sf.Session()
    s.run_string(f'MAKE_SPHERE s=1 RADIUS_EQUAL 6\nTRIANGULATE\nSAVE "{tmp_path / "ball.obj"}"\n')
    out = capsys.readouterr().out
    assert "TRIANGULATE:" in out and "0 boundary edges" in out and "genus 0" in out
    assert s.meshes[1].faces.shape[0] > 0
    mesh = trimesh.load(tmp_path / "ball.obj", force="mesh")
    assert mesh.is_watertight and abs(mesh.euler_number) == 2


def test_triangulate_needs_particles():
    s = sf.Session()
    try:
        s.run_string("TRIANGULATE\n")
    except sf.ScriptError as exc:
        assert "at least 3 particles" in str(exc)
    else:
        raise AssertionError("TRIANGULATE on an empty system must fail")
