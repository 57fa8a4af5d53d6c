"""`surfels run` and `surfels info`."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

import surfels
from surfels.cli import app

runner = CliRunner()


@pytest.fixture(autouse=True)
def _only_own_commands(monkeypatch):
    """Only the script language's own commands and PLY files (see tests/script/conftest.py)."""
    from surfels import session as session_module
    from surfels.script import commands as cmds

    monkeypatch.setattr(cmds, "REGISTRARS", [])
    monkeypatch.setattr(cmds, "COMMANDS", {k: v for k, v in cmds.COMMANDS.items()
                                           if v.__module__ == cmds.__name__})
    monkeypatch.setattr(session_module, "LOADERS", {".ply": session_module.LOADERS[".ply"]})
    monkeypatch.setattr(session_module, "SAVERS", {".ply": session_module.SAVERS[".ply"]})
    monkeypatch.setattr(cmds, "PLUGINS", {n: f"surfels._not_built_{i}:handler"
                                          for i, n in enumerate(cmds.PLUGINS)})


def _invoke(args, cwd):
    old = os.getcwd()
    os.chdir(cwd)
    try:
        return runner.invoke(app, args)
    finally:
        os.chdir(old)


def _stderr(result):
    return getattr(result, "stderr", "") or result.output


def test_run_success_prints_particle_number_and_resolves_paths(tmp_path):
    (tmp_path / "scripts" / "parts").mkdir(parents=True)
    (tmp_path / "scripts" / "build.surf").write_text(
        '# a sphere and a sheet\nMAKE_SPHERE s=1 RADIUS_EQUAL 3\nANIMATE 5\nSAVE "out/ball.ply"\n'
        'PARTICLE NUMBER\nSCRIPT "parts/sheet.surf"\n')
    (tmp_path / "scripts" / "out").mkdir()
    (tmp_path / "scripts" / "parts" / "sheet.surf").write_text(
        'FOCUS 2\nDEFAULT s=0.5\nSAVE "sheet.ply"\nPARTICLE NUMBER\n')
    r = _invoke(["run", "scripts/build.surf"], tmp_path)
    assert r.exit_code == 0, r.output
    ball = surfels.load(tmp_path / "scripts" / "out" / "ball.ply")
    assert r.stdout.split() == [str(ball.n), "100"]
    assert surfels.load(tmp_path / "scripts" / "parts" / "sheet.ply").n == 100


def test_error_on_line_7_keeps_earlier_saves_complete(tmp_path):
    lines = ['DEFAULT s=1', 'SAVE "one.ply"', 'MAKE_SPHERE 5 0 0 s=1 RADIUS_EQUAL 2',
             'SAVE "one.ply"', 'FOCUS 2', 'MAKE_TORUS 4 1 SIZE = 1',
             'MAKE_TORUS 1 4   SIZE = 1', 'SAVE "never.ply"']
    (tmp_path / "name.surf").write_text("\n".join(lines) + "\n")
    r = _invoke(["run", "name.surf", "--quiet"], tmp_path)
    assert r.exit_code != 0
    err = _stderr(r).strip().splitlines()
    assert len(err) == 1 and re.match(r"^error: name\.surf:7:1: MAKE_TORUS: .*minor", err[0]), err
    one = surfels.load(tmp_path / "one.ply")  # the second SAVE: complete and loadable
    expected = surfels.Session()
    expected.run_string("\n".join([lines[0], lines[2]]))  # the same state, no SAVE into cwd
    assert one.n == expected.system.n
    assert np.allclose(one.positions, expected.system.positions, atol=1e-5)
    assert not (tmp_path / "never.ply").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temp files


def test_syntax_error_on_line_7_runs_nothing(tmp_path):
    text = "DEFAULT s=1\nSAVE \"a.ply\"\n\n# c\n\nANIMATE 2\nMAKE_SPHERE s=1 RADIUS 4\n"
    (tmp_path / "name.surf").write_text(text)
    r = _invoke(["run", "name.surf"], tmp_path)
    assert r.exit_code == 1
    assert "name.surf:7:17: MAKE_SPHERE: unexpected 'RADIUS'; expected RADIUS_EQUAL" in _stderr(r)
    assert not (tmp_path / "a.ply").exists()  # parsed whole before anything ran


def test_missing_script_and_not_built(tmp_path):
    r = _invoke(["run", "nope.surf"], tmp_path)
    assert r.exit_code == 1 and "nope.surf: no such script file" in _stderr(r)
    (tmp_path / "m.surf").write_text("DEFAULT s=1\nCOMPUTE CORRESPONDENCE\n")
    r = _invoke(["run", "m.surf"], tmp_path)
    assert r.exit_code == 1 and "m.surf:2:1: COMPUTE CORRESPONDENCE:" in _stderr(r)
    assert "not built yet" in _stderr(r)


def test_quit_exits_zero(tmp_path):
    (tmp_path / "q.surf").write_text("DEFAULT s=1\nQUIT\nLOAD \"missing.ply\"\n")
    r = _invoke(["run", "q.surf"], tmp_path)
    assert r.exit_code == 0, r.output


def test_info(tmp_path):
    system = surfels.sphere(3.0, 0.5, (1, 2, 3))
    system.sizes[:10] = 0.25
    surfels.save(system, tmp_path / "s.ply")
    r = _invoke(["info", "s.ply"], tmp_path)
    assert r.exit_code == 0, r.output
    out = r.stdout
    assert f"s.ply: {system.n} particles" in out
    assert "sizes: 0.25 .. 0.5" in out
    lo, hi = system.positions.min(0), system.positions.max(0)
    for axis, a, b in zip("xyz", lo, hi):
        m = re.search(rf"^{axis}: (\S+) \.\. (\S+)$", out, re.M)
        assert m and float(m.group(1)) == pytest.approx(a, abs=1e-4)
        assert float(m.group(2)) == pytest.approx(b, abs=1e-4)
    r = _invoke(["info", "nope.ply"], tmp_path)
    assert r.exit_code == 1 and "nope.ply: no such file" in _stderr(r)
    (tmp_path / "bad.ply").write_text("not a ply\n")
    r = _invoke(["info", "bad.ply"], tmp_path)
    assert r.exit_code == 1 and "bad.ply" in _stderr(r)


@pytest.mark.parametrize("cmd", ["run", "info"])
def test_help(cmd):
    r = runner.invoke(app, [cmd, "--help"])
    assert r.exit_code == 0 and "Usage" in r.output


def test_progress_bar_on_a_terminal_like_stderr(tmp_path):
    """The real console script: progress goes to stderr, stdout stays clean."""
    (tmp_path / "p.surf").write_text("DEFAULT s=1\nANIMATE 20\nPARTICLE NUMBER\n")
    env = dict(os.environ, COLUMNS="100", FORCE_COLOR="1", TTY_COMPATIBLE="1", TTY_INTERACTIVE="1")
    p = subprocess.run([sys.executable, "-c", "from surfels.cli import app; app()", "run", "p.surf"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["100"]
    assert "ANIMATE" in p.stderr
    q = subprocess.run([sys.executable, "-c", "from surfels.cli import app; app()", "run", "-q",
                        "p.surf"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert q.returncode == 0 and "ANIMATE" not in q.stderr


def test_a_bug_in_a_handler_is_one_line_with_its_location(tmp_path, monkeypatch):
    from surfels.script import commands

    def broken(session, cmd):
        raise ZeroDivisionError("oops")

    commands.register_command("BROKEN", broken)
    (tmp_path / "b.surf").write_text("DEFAULT s=1\n\n  BROKEN 3\n")
    r = _invoke(["run", "b.surf"], tmp_path)
    assert r.exit_code == 1  # a failure like any other (2 is for usage errors)
    err = _stderr(r).strip().splitlines()
    assert err == ["error: b.surf:3:3: BROKEN 3: internal error ZeroDivisionError: oops (please report it)"]
