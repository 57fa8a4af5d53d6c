"""The jobs file, one job run in-process (no Dask), and the missing-extra message."""

from __future__ import annotations

import json
import sys

import pytest
from typer.testing import CliRunner

import surfels
from surfels.batch.execute import RECORD, WORK_TAG, headline, prepare, read_record, run_job
from surfels.batch.jobs import load_jobs, parse_args
from surfels.cli.batch import SURFELS
from surfels.errors import FileFormatError, ValidationError


def _toml(tmp_path, text: str):
    p = tmp_path / "jobs.toml"
    p.write_text(text)
    return p


def test_toml_jobs_resolve_inputs_against_the_file_and_outputs_into_their_folder(tmp_path):
    p = _toml(tmp_path, 'out = "res"\n[[job]]\nkind = "sample"\nargs = "in/a.obj a.ply -s 2"\n'
                        '[[job]]\nname = "m"\nkind = "morph"\n'
                        'args = ["sphere:radius=3", "b.ply", "--out", "fr"]\nout = "elsewhere"\n')
    jobs = load_jobs(p)
    assert [j.name for j in jobs] == ["sample-1", "m"]
    assert jobs[0].folder == tmp_path / "res" / "sample-1"
    assert jobs[1].folder == tmp_path / "elsewhere"
    _, ctx = parse_args(jobs[0], SURFELS)
    assert ctx.params["input"] == tmp_path / "in" / "a.obj" and ctx.params["size"] == 2.0
    _, ctx = parse_args(jobs[1], SURFELS)
    assert ctx.params["source"] == "sphere:radius=3"          # a spec stays a spec
    assert ctx.params["destination"] == str(tmp_path / "b.ply")
    assert load_jobs(p, out=tmp_path / "o2")[0].folder == tmp_path / "o2" / "sample-1"


def test_csv_jobs(tmp_path):
    p = tmp_path / "many.csv"
    p.write_text('name,kind,args\nball,sample,"a.obj a.ply"\n,render,"a.ply --out a.png"\n')
    jobs = load_jobs(p)
    assert [(j.name, j.kind, j.args) for j in jobs] == [
        ("ball", "sample", ["a.obj", "a.ply"]), ("render-2", "render", ["a.ply", "--out", "a.png"])]
    assert jobs[0].folder == tmp_path / "many" / "ball"
    p.write_text("name,what\nx,y\n")
    with pytest.raises(FileFormatError, match="kind and args"):
        load_jobs(p)


@pytest.mark.parametrize("text,match", [
    ("[[job]\n", "not valid TOML"),
    ("x = 1\n", "no jobs"),
    ('[[job]]\nname="a"\nkind="mesh"\nargs="a b"\n[[job]]\nname="a"\nkind="mesh"\nargs="c d"\n',
     "used twice"),
])
def test_bad_jobs_files_are_one_line_errors(tmp_path, text, match):
    with pytest.raises(FileFormatError, match=match):
        load_jobs(_toml(tmp_path, text))


def test_bad_entries_become_failed_jobs_not_a_stop(tmp_path):
    jobs = load_jobs(_toml(tmp_path, '[[job]]\nkind = "bake"\nargs = "x"\n'
                                     '[[job]]\nkind = "mesh"\n'
                                     '[[job]]\nname = "../up"\nkind = "mesh"\nargs = "a b"\n'))
    assert "unknown kind 'bake'" in jobs[0].error
    assert "no args" in jobs[1].error
    assert "must be letters" in jobs[2].error and jobs[2].folder.parent == tmp_path / "jobs"


@pytest.mark.parametrize("args,match", [("a.ply /tmp/abs.ply", "relative name"),
                                        ("a.ply ../up.ply", "relative name")])
def test_outputs_must_stay_in_the_job_folder(tmp_path, args, match):
    job = load_jobs(_toml(tmp_path, f'[[job]]\nkind = "sample"\nargs = "{args}"\n'))[0]
    with pytest.raises(ValidationError, match=match):
        parse_args(job, SURFELS)


def test_a_job_may_not_start_its_own_cluster(tmp_path):
    job = load_jobs(_toml(tmp_path, '[[job]]\nkind = "render"\n'
                                    'args = "f/*.ply --out m.mp4 --workers 2"\n'))[0]
    with pytest.raises(ValidationError, match="not allowed inside a batch job"):
        parse_args(job, SURFELS)


def test_headline_figures_from_the_commands_lines():
    figs = headline("7 frames in out/ (final.ply)\nconverged after 600 iterations in 4.8 s: "
                    "71 particles, 44 born, 12 removed, residual 0.070 r(1,1), eps 1\n")
    assert figs == {"frames": 7, "iterations": 600, "particles": 71, "born": 44, "removed": 12,
                    "residual_r": 0.07, "converged": True}
    assert headline("not converged: stopped after 9 iterations in 1 s: 3 particles")[
        "converged"] is False
    assert headline("settled (the residual stopped falling above the tolerance 0.08 r(1,1): "
                    "...) after 2185 iterations in 13.7 s: 2996 particles")["converged"] is True
    # the mesh report's "(0 faces)" is no face count of the mesh
    figs = headline("wrote m.obj: 170 vertices, 336 faces from 171 particles\n"
                    "faces                          336\n  of < 50 faces                0 (0 faces)\n")
    assert figs["faces"] == 336 and figs["vertices"] == 170


def test_one_job_in_process_commits_its_folder_and_a_rerun_is_skipped(tmp_path):
    surfels.save(surfels.sphere(4.0), tmp_path / "ball.ply")
    p = _toml(tmp_path, '[[job]]\nname = "r"\nkind = "render"\n'
                        'args = "ball.ply --out pic.png --size 64x48"\n'
                        '[[job]]\nname = "bad"\nkind = "mesh"\nargs = "missing.ply m.obj"\n')
    good, bad = load_jobs(p)
    key, old = prepare(good, "v", SURFELS)
    assert old is None
    rec = run_job(good, key, "v", threads=1, command_line=SURFELS)
    assert rec["status"] == "done" and rec["exit_code"] == 0
    assert (good.folder / "pic.png").stat().st_size > 0
    assert json.loads((good.folder / RECORD).read_text())["key"] == key
    assert rec["figures"]["particles"] == surfels.load(tmp_path / "ball.ply").n
    assert rec["input_files"] == [str(tmp_path / "ball.ply")] and rec["numba_threads"] == 1
    params = rec["parameters"]    # every parameter of the command, defaults included
    assert params["size"] == [64, 48] and params["out"] == "pic.png" and params["fps"] == 24.0
    assert params["mesh_mode"] == "shaded" and params["inputs"] == [str(tmp_path / "ball.ply")]
    assert prepare(good, "v", SURFELS)[1] is not None          # same key, committed: skipped
    assert prepare(good, "v2", SURFELS)[1] is None             # another version: redone
    (tmp_path / "ball.ply").write_bytes((tmp_path / "ball.ply").read_bytes())
    # the input's stat changed (mtime): redone (mtime_ns resolution, so force a change)
    import os

    st = os.stat(tmp_path / "ball.ply")
    os.utime(tmp_path / "ball.ply", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert prepare(good, "v", SURFELS)[1] is None
    rec = run_job(bad, prepare(bad, "v", SURFELS)[0], "v", command_line=SURFELS)
    assert rec["status"] == "failed" and rec["exit_code"] == 1
    assert rec["error"].startswith("error: ") and "missing.ply" in rec["error"]
    assert "\n" not in rec["error"]
    assert [x.name for x in bad.folder.iterdir()] == [RECORD]
    assert read_record(bad.folder)["status"] == "failed"
    assert not [x for x in good.folder.parent.iterdir() if WORK_TAG in x.name]


def test_batch_without_distributed_says_how_to_install(tmp_path, monkeypatch):
    from surfels.cli import app

    monkeypatch.setitem(sys.modules, "distributed", None)   # import distributed fails
    res = CliRunner().invoke(app, ["batch", str(_toml(tmp_path, "x = 1\n"))])
    assert res.exit_code == 1
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "pip install 'surfels[batch]'" in lines[0]
    for k in range(2):
        surfels.save(surfels.sphere(3.0 + k), tmp_path / f"f_{k}.ply")
    res = CliRunner().invoke(app, ["render", str(tmp_path / "f_*.ply"), "--out",
                                   str(tmp_path / "m.mp4"), "--workers", "2"])
    assert res.exit_code == 1 and "pip install 'surfels[batch]'" in res.output
    assert not (tmp_path / "m.mp4").exists()


def test_a_run_job_writes_into_its_folder_and_reads_its_listed_inputs(tmp_path):
    surfels.save(surfels.sphere(4.0), tmp_path / "ball.ply")
    (tmp_path / "scripts").mkdir()
    (tmp_path / "scripts" / "copy.surf").write_text('LOAD "ball.ply"\nPARTICLE NUMBER\n'
                                                    'SAVE "copy.ply"\n')
    job = load_jobs(_toml(tmp_path, '[[job]]\nname = "s"\nkind = "run"\n'
                                    'args = "scripts/copy.surf -q"\ninputs = ["ball.ply"]\n'))[0]
    key, _ = prepare(job, "v", SURFELS)
    rec = run_job(job, key, "v", command_line=SURFELS)
    assert rec["status"] == "done", rec["error"]
    assert sorted(p.name for p in job.folder.iterdir()) == ["copy.ply", "copy.surf", RECORD]
    assert surfels.load(job.folder / "copy.ply").n == surfels.load(tmp_path / "ball.ply").n
    assert not (tmp_path / "scripts" / "copy.ply").exists()      # not beside the original
    assert rec["input_files"] == [str(tmp_path / "scripts" / "copy.surf"),
                                  str(tmp_path / "ball.ply")]
    # without its input listed the script fails at its LOAD line, in one line
    job.inputs = []
    rec = run_job(job, prepare(job, "v", SURFELS)[0], "v", command_line=SURFELS)
    assert rec["status"] == "failed" and "copy.surf:1" in rec["error"] and "\n" not in rec["error"]


def test_a_batch_runs_on_the_command_line_it_is_handed(tmp_path):
    """The batch knows no CLI: a job's command, its exit status and its one-line error
    come from the ``CommandLine`` handed in (here a two-command typer app)."""
    import typer
    import typer.main

    from surfels.batch.jobs import CommandLine

    fake = typer.Typer()

    @fake.command()
    def run(script: str) -> None:
        script = str(script)  # the batch hands in its copy's path
        text = open(script).read()
        if "fail" in text:
            raise RuntimeError("told to fail")
        with open(script + ".said", "w") as fh:
            fh.write(text.upper())

    @fake.command()
    def other() -> None:  # a group needs two commands
        pass

    def error_code(exc: BaseException) -> int:
        print(f"error: fake says {exc}", file=sys.stderr)
        return 7

    line = CommandLine(lambda: typer.main.get_command(fake).commands, error_code, 5)
    (tmp_path / "ok.txt").write_text("hello")
    (tmp_path / "bad.txt").write_text("fail\nnow")
    ok, bad = load_jobs(_toml(tmp_path, '[[job]]\nname = "ok"\nkind = "run"\nargs = "ok.txt"\n'
                                        '[[job]]\nname = "bad"\nkind = "run"\nargs = "bad.txt"\n'))
    rec = run_job(ok, prepare(ok, "v", line)[0], "v", command_line=line)
    assert rec["status"] == "done", rec["error"]
    assert (ok.folder / "ok.txt.said").read_text() == "HELLO"
    assert rec["parameters"] == {"script": str(tmp_path / "ok.txt")}
    rec = run_job(bad, prepare(bad, "v", line)[0], "v", command_line=line)
    assert (rec["status"], rec["exit_code"]) == ("failed", 7)
    assert rec["error"] == "error: fake says told to fail"


def test_the_batch_modules_import_no_cli_module():
    """Only the package's ``run_batch`` names the surfels CLI (it binds its commands)."""
    import ast
    from pathlib import Path

    folder = Path(surfels.__file__).parent / "batch"
    for path in folder.glob("*.py"):
        if path.name == "__init__.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            assert not any("cli" in n.split(".") for n in names), f"{path.name} imports {names}"
