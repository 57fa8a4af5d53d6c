"""The README's "Python in a minute" example runs as written."""

from pathlib import Path

import trimesh

README = Path(__file__).resolve().parents[1] / "README.md"


def test_python_in_a_minute_runs(tmp_path, monkeypatch):
    text = README.read_text()
    block = text.split("## Python in a minute", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block, "README.md", "exec"), scope)
    assert (tmp_path / "ball.ply").is_file()
    mesh = trimesh.load(tmp_path / "torus.obj", force="mesh")
    assert mesh.is_watertight and mesh.euler_number == 0  # the morph made a torus
