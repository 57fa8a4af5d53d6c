"""``surfels mesh IN.ply OUT.obj``."""

from __future__ import annotations

from typer.testing import CliRunner

import surfels
from surfels.cli import app
from surfels.mesh import load_mesh, mesh_quality


def test_mesh_command_writes_the_mesh_and_prints_the_report(tmp_path):
    surfels.save(surfels.torus(8.0, 3.5), tmp_path / "t.ply")
    res = CliRunner().invoke(app, ["mesh", str(tmp_path / "t.ply"), str(tmp_path / "t.obj")])
    assert res.exit_code == 0, res.output
    assert "genus per component" in res.output and "boundary edges" in res.output
    q = mesh_quality(load_mesh(tmp_path / "t.obj"))
    assert q.watertight and q.euler == 0
    lines = {ln.split("  ")[0]: ln.split()[-1] for ln in res.output.splitlines() if "  " in ln}
    assert lines["genus per component (closed)"] == "1" and lines["watertight"] == "True"


def test_mesh_command_errors(tmp_path):
    surfels.save(surfels.plane(), tmp_path / "p.ply")
    res = CliRunner().invoke(app, ["mesh", str(tmp_path / "p.ply"), str(tmp_path / "p.xyz")])
    assert res.exit_code == 1 and "use one of" in res.output
    res = CliRunner().invoke(app, ["mesh", str(tmp_path / "nope.ply"), str(tmp_path / "p.obj")])
    assert res.exit_code == 1
    assert not (tmp_path / "p.obj").exists()
