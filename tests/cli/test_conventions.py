"""CLI conventions (issue 20 item 4-5, issue 21 items 6-7): -h, --version, help that shows
flags as flags and defaults, --quiet, one-line errors with exit 2 (usage) / 1 (failure) /
3 (a morph that did not converge), --color R,G,B."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

import surfels
from surfels._cache import MESSAGE as CACHE_MESSAGE
from surfels.cli import EXIT_FAILURE, EXIT_NOT_CONVERGED, EXIT_USAGE, app
from surfels.cli.morph import estimated_total, time_left

runner = CliRunner()
COMMANDS = ["bench", "sample", "run", "info", "mesh", "render", "morph", "demo", "ui"]
LONG = ["sample", "run", "render", "morph", "demo"]


def _err_lines(r):
    # the one-time cache notice comes from whichever command first compiles a kernel in
    # this test process (a cold cache: a fresh clone, or kernels changed since)
    return [ln for ln in (r.stderr or "").splitlines() if ln.strip() and ln != CACHE_MESSAGE]


def one_line_failure(r, code, *needles):
    """The result failed with ``code``, printed exactly one line on stderr, no traceback."""
    assert r.exit_code == code, (r.exit_code, r.output)
    err = _err_lines(r)
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert "Traceback" not in r.output
    for n in needles:
        assert n in err[0], (n, err[0])
    return err[0]


@pytest.mark.parametrize("cmd", COMMANDS)
def test_every_command_has_h_with_flags_and_defaults(cmd):
    r = runner.invoke(app, [cmd, "-h"])
    assert r.exit_code == 0, r.output
    assert r.output.startswith(f"Usage: surfels {cmd}")
    assert "<bool>" not in r.output and "{" not in r.output.splitlines()[0]
    assert "-h, --help" in r.output
    if cmd in LONG:
        assert "-q, --quiet" in r.output


def test_help_shows_defaults_and_flags_and_complete_short_help():
    r = runner.invoke(app, ["sample", "-h"])
    assert "[default: 10; x>=0]" in r.output and "Usage: surfels sample [OPTIONS] INPUT OUTPUT" in r.output
    assert "  --ascii " in r.output  # a flag, no value
    top = runner.invoke(app, ["-h"]).output
    for cmd in COMMANDS:
        line = next(ln for ln in top.splitlines() if ln.strip().startswith(cmd + " "))
        assert not line.rstrip().endswith("..."), line  # no description cut mid-sentence


def test_version():
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and r.output.startswith("surfels ")


@pytest.mark.parametrize("args,needle", [
    (["render", "x.ply", "--out", "y.png", "--view", "30"], "AZIMUTH,ELEVATION"),
    (["render", "x.ply", "--out", "y.png", "--size", "800"], "WxH"),
    (["render", "x.ply", "--out", "y.png", "--color", "pair"], "correspondence ids"),
    (["render", "x.ply", "--out", "y.png", "--color", "2,0,0"], "R,G,B"),
    (["sample", "a.npy", "b.ply", "-k", "-1"], "--iterations"),
    (["sample", "a.npy", "b.ply", "--shape", "1,2"], "--shape"),
    (["sample", "a.npy", "b.obj"], ".ply"),
    (["morph", "sphere:radius=3", "sphere:radius=3", "--out", "o", "--macro", "bogus"], "--macro"),
    (["morph", "sphere:radius=3", "sphere:radius=3", "--out", "o", "--correspondence", "x"],
     "--correspondence"),
    (["nope"], "No such command"),
    (["info"], "Missing argument"),
    (["info", "x.ply", "--bogus"], "--bogus"),
    (["bench", "--sizes", "ten"], "--sizes"),
])
def test_usage_errors_are_one_line_and_exit_2(args, needle, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    line = one_line_failure(runner.invoke(app, args), EXIT_USAGE, needle)
    assert line.endswith("-h')")  # says where the help is


@pytest.fixture
def files(tmp_path):
    sphere = surfels.sphere(3.0)
    surfels.save(sphere, tmp_path / "s.ply")
    # x as a list property: plyfile reads it, the loader must refuse it (issue 21 item 7)
    (tmp_path / "list.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty list uchar float x\nproperty float y\n"
        "property float z\nend_header\n2 1 2 0 0\n1 3 0 0\n")
    surfels.save(surfels.ParticleSystem(np.zeros((0, 3)), np.zeros((0, 3))), tmp_path / "p0.ply")
    surfels.save(surfels.ParticleSystem([[0.0, 0, 0]], [[0, 0, 1.0]]), tmp_path / "p1.ply")
    n = 6
    surfels.save(surfels.ParticleSystem(np.zeros((n, 3)), np.tile([0, 0, 1.0], (n, 1))),
                 tmp_path / "same.ply")
    (tmp_path / "huge.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n3e38 0 0\n0 1 0\n1 0 0\n")  # 'negative dimensions'
    os.symlink("/dev/zero", tmp_path / "zero.ply")
    x = np.linspace(0, 8, n)
    surfels.save(surfels.ParticleSystem(np.stack([x, 0 * x, 0 * x], 1), np.tile([0, 0, 1.0], (n, 1))),
                 tmp_path / "line.ply")
    return tmp_path


@pytest.mark.parametrize("args,needle", [
    (["info", "missing.ply"], "no such file"),
    (["info", "."], "is a folder"),
    (["info", "list.ply"], "is a list"),
    (["mesh", "list.ply", "m.obj"], "is a list"),
    (["render", "list.ply", "--out", "r.png"], "is a list"),
    (["mesh", "p0.ply", "m.obj"], "at least 3"),
    (["mesh", "p1.ply", "m.obj"], "at least 3"),
    (["mesh", "same.ply", "m.obj"], "no triangle"),
    (["mesh", "huge.ply", "m.obj"], "coordinate limit"),
    (["sample", "missing.nii", "m.ply"], "no such file"),
    (["sample", "zero.ply", "m.ply"], "character device"),  # grew to 3-5 GB
    (["mesh", "line.ply", "m.obj"], "no triangle"),
    (["morph", "sphere:radius=1e308", "sphere:radius=3", "--out", "o"], "radius 1e+308 is out of range"),
    (["morph", "sphere:radius=3", "plane:nx=100000000", "--out", "o"], "from 1 to 5,000,000"),  # hung
    (["morph", "sphere:radius=3000,size=0.01", "sphere:radius=3", "--out", "o"], "4.44e+11 particles"),
    (["morph", "sphere:radius=4", "torus:major=8,minor=3", "--out", "o", "--correspondence",
      "spherical"], "spherical image"),
    (["render", "s.ply", "--out", "r.jpg"], ".png, .gif or .mp4"),
    (["mesh", "s.ply", "nodir/m.obj"], "folder nodir does not exist"),
    (["render", "s.ply", "--out", "nodir/r.png"], "folder nodir does not exist"),
    (["sample", "s.ply", "nodir/m.ply", "-q"], "folder nodir does not exist"),
])
def test_failures_are_one_line_and_exit_1(args, needle, files, monkeypatch):
    monkeypatch.chdir(files)
    one_line_failure(runner.invoke(app, args), EXIT_FAILURE, needle)
    assert not any((files / f).exists() for f in ("m.obj", "r.png", "m.ply", "nodir"))


@pytest.mark.timeout(60)
@pytest.mark.parametrize("spec,needle", [
    ("sphere:radius=1e308", "radius 1e+308 is out of range"),          # OverflowError
    ("sphere:radius=inf", "radius inf is out of range"),
    ("torus:major=1e200,minor=1", "major 1e+200 is out of range"),       # numpy 'size exceeded'
    ("sphere:radius=3,size=1e-300", "size=1e-300 is out of range"),     # int(inf)
    ("sphere:radius=3,center=1e300/0/0", "center component 1e+300"),
    ("cylinder:radius=5,height=5,bump=1e308", "bump 1e+308"),
    ("plane:nx=100000000", "nx=100000000 is out of range"),             # ran for minutes
    ("plane:nx=0", "nx=0 is out of range"),
    ("cylinder:radius=1e8,height=1e8", "more than the limit of 5,000,000"),  # MemoryError
    ("sphere:radius=2000+sphere:radius=2000,center=5000/0/0", "more than the limit"),
])
def test_shape_specs_bound_their_numbers_before_building(spec, needle):
    from surfels.errors import ValidationError
    from surfels.morph.specs import parse_shape

    with pytest.raises(ValidationError) as e:
        parse_shape(spec)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_shape_specs_within_the_bounds_still_build():
    from surfels.morph.specs import parse_shape

    for spec in ("sphere:radius=5,size=0.5,center=1e3/0/-1e3", "plane:nx=1,ny=3", "torus:major=8,minor=3",
                 "cylinder:radius=5,height=20,bump=2"):
        system, _ = parse_shape(spec)
        assert system.n >= 3 and np.isfinite(system.positions).all()


def test_info_refuses_a_fifo_before_reading(tmp_path, monkeypatch):
    os.mkfifo(tmp_path / "pipe.ply")  # reading it would block forever
    monkeypatch.chdir(tmp_path)
    one_line_failure(runner.invoke(app, ["info", "pipe.ply"]), EXIT_FAILURE, "named pipe")


def test_color_takes_an_rgb_triple(files):
    for spec in ("1,0,0", "1 0 0"):
        out = files / f"red{spec[1]}.png"
        r = runner.invoke(app, ["render", str(files / "s.ply"), "--out", str(out), "--size",
                                "64x48", "--color", spec])
        assert r.exit_code == 0, r.output
        import imageio.v3 as iio

        img = iio.imread(out).astype(int)
        red = (img[..., 0] - img[..., 2] > 60) & (img[..., 0] - img[..., 1] > 60)
        assert red.sum() > 50


def test_estimated_total_follows_the_residual_decay():
    tol = 0.1
    res = [2.0 * np.exp(-0.01 * k) for k in range(200)]  # crosses tol at k = 300
    assert estimated_total(res, tol, 199, 5000) == pytest.approx(300, abs=3)
    assert estimated_total([1.0] * 100, tol, 99, 5000) == 5000  # a stall: the cap
    assert estimated_total(res[:1], tol, 0, 5000) == 5000
    assert estimated_total(res, tol, 199, 250) == 250  # never beyond the cap


def test_time_left_is_the_estimated_iterations_at_the_pace_so_far():
    assert time_left(200, 300, 5000, 10.0) == pytest.approx(5.0)   # 100 more at 20 / s
    assert time_left(200, 5000, 5000, 10.0) is None                # no estimate: the cap
    assert time_left(0, 300, 5000, 0.0) is None
    assert time_left(300, 300, 5000, 10.0) == 0.0


def test_morph_exit_status_says_whether_it_converged(tmp_path):
    r = runner.invoke(app, ["morph", "sphere:radius=3", "sphere:radius=3.3", "--out",
                            str(tmp_path / "a"), "--every", "200", "--max-iterations", "20", "-q"])
    assert r.exit_code == EXIT_NOT_CONVERGED, r.output
    last = r.stdout.strip().splitlines()[-1]
    assert last.startswith("not converged") and "residual" in last and "exit status 3" in last
    assert (tmp_path / "a" / "final.ply").exists()  # the frames are kept
    r = runner.invoke(app, ["morph", "sphere:radius=3", "sphere:radius=3.3", "--out",
                            str(tmp_path / "b"), "--every", "200", "--max-iterations", "3000",
                            "-q"])
    assert r.exit_code == 0, r.output
    assert r.stdout.strip().splitlines()[-1].startswith("converged")


def _cli(args, cwd, extra="", env=None):
    code = ("import resource, signal, sys\nfrom surfels.cli import app\n" + extra + "app()\n")
    return subprocess.run([sys.executable, "-c", code] + args, cwd=cwd, capture_output=True,
                          text=True, timeout=600, env=env)


@pytest.mark.parametrize("cmd", ["sample", "mesh", "morph", "render", "run"])
def test_a_full_disk_is_one_line_and_leaves_no_file(cmd, files):
    # a file-size limit makes every write past 4 KiB fail with an OSError, as a full disk does
    np.save(files / "ball.npy", (np.linalg.norm(np.mgrid[:16, :16, :16] - 7.5, axis=0) < 5)
            .astype(float))
    (files / "big.surf").write_text('MAKE_SPHERE s=0.3 RADIUS_EQUAL 4\nSAVE "out.ply"\n')
    args = {"run": ["run", "big.surf", "-q"],  # issue 21: one clean line, as it was
            "sample": ["sample", "ball.npy", "out.ply", "--iso", "0.5", "-q"],
            "mesh": ["mesh", "s.ply", "out.obj"],
            "morph": ["morph", "sphere:radius=8", "sphere:radius=8.5", "--out", "mo", "-q",
                      "--max-iterations", "2"],
            "render": ["render", "s.ply", "--out", "out.png", "--size", "640x480", "-q"]}[cmd]
    limit = ("signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
             "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))\n")
    p = _cli(args, files, limit)
    # a cold kernel cache (a clean clone) adds the one-time compile notice, which is no error
    err = [ln for ln in p.stderr.splitlines() if ln.strip() and ln != CACHE_MESSAGE]
    assert p.returncode == EXIT_FAILURE, (p.returncode, p.stderr)
    assert len(err) == 1 and err[0].startswith("error: ") and "Traceback" not in p.stderr, err
    assert "File too large" in err[0] or "No space" in err[0]
    left = [f.name for f in files.rglob("*") if ".surfels-" in f.name]
    assert left == []  # the temp file went with the error
    assert not any((files / f).exists() for f in ("out.ply", "out.obj", "out.png"))


def test_quiet_silences_the_progress_bars(tmp_path):
    np.save(tmp_path / "ball.npy", (np.linalg.norm(np.mgrid[:16, :16, :16] - 7.5, axis=0) < 5)
            .astype(float))
    env = dict(os.environ, COLUMNS="100", FORCE_COLOR="1", TTY_COMPATIBLE="1", TTY_INTERACTIVE="1")
    loud = _cli(["sample", "ball.npy", "a.ply", "--iso", "0.5"], tmp_path, env=env)
    quiet = _cli(["sample", "ball.npy", "b.ply", "--iso", "0.5", "--quiet"], tmp_path, env=env)
    assert loud.returncode == 0 and quiet.returncode == 0, (loud.stderr, quiet.stderr)
    assert "settle" in loud.stderr and "settle" not in quiet.stderr


def test_sample_leaves_an_existing_output_alone_when_nothing_comes_out(tmp_path):
    # issue 21: a sample that made 0 particles replaced a 117-particle out.ply, then crashed
    surfels.save(surfels.sphere(3.0), tmp_path / "out.ply")
    before = (tmp_path / "out.ply").read_bytes()
    np.save(tmp_path / "flat.npy", np.zeros((4, 4, 4)))  # nothing crosses any iso level
    r = runner.invoke(app, ["sample", str(tmp_path / "flat.npy"), str(tmp_path / "out.ply"),
                            "--iso", "0.5", "-q"])
    one_line_failure(r, EXIT_FAILURE)
    assert (tmp_path / "out.ply").read_bytes() == before


HELP_ALL = ("import sys\nfrom surfels.cli import app\n"
            "for cmd in sys.argv[1:]:\n"
            "    print('=== ' + cmd, flush=True)\n"
            "    try:\n"
            "        app(([] if cmd == '-' else [cmd]) + ['-h'], prog_name='surfels')\n"
            "    except SystemExit:\n"
            "        pass\n")


@pytest.mark.parametrize("width", [60, 100])
def test_help_fits_the_terminal(width, tmp_path):
    """Every help, the top-level one too, is wrapped to the terminal's width (COLUMNS) with
    its descriptions whole, as a terminal shows it (a real process: rich reads the width
    when it starts)."""
    env = dict(os.environ, COLUMNS=str(width))
    commands = COMMANDS + ["batch"]
    p = subprocess.run([sys.executable, "-c", HELP_ALL, "-"] + commands, cwd=tmp_path,
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr
    pages = p.stdout.split("=== ")[1:]
    assert [pg.splitlines()[0] for pg in pages] == ["-"] + commands
    for page in pages:
        name, *lines = page.splitlines()
        assert lines and lines[0].startswith("Usage: surfels"), (name, lines[:2])
        too_long = [ln for ln in lines if len(ln) > width]
        assert too_long == [], (name, too_long)
        assert not any(ln.rstrip().endswith("...") for ln in lines[1:]), name  # not cut


def _bar_env(tmp_path):
    return dict(os.environ, COLUMNS="100", FORCE_COLOR="1", TTY_COMPATIBLE="1",
                TTY_INTERACTIVE="1")


@pytest.mark.parametrize("cmd", ["morph", "render", "run"])
def test_quiet_silences_every_long_commands_bar(cmd, tmp_path):
    """--quiet on the other long commands (sample: above): the bar a terminal gets is gone,
    the result is the same. (demo passes its --quiet to the same stage bars as render.)"""
    frames = tmp_path / "frames"
    frames.mkdir()
    for k in range(3):
        surfels.save(surfels.sphere(3.0 + k), frames / f"frame_{k:04d}.ply")
    (tmp_path / "s.surf").write_text("MAKE_SPHERE s=1 RADIUS_EQUAL 4\nANIMATE 60\n"
                                     "PARTICLE NUMBER\n")
    args, label = {
        "morph": (["morph", "sphere:radius=3", "sphere:radius=3.3", "--out", "{o}",
                   "--max-iterations", "10"], "morph"),
        "render": (["render", "frames/frame_*.ply", "--out", "{o}.gif", "--size", "96x72"],
                   "rendering frames"),
        "run": (["run", "s.surf"], "ANIMATE"),
    }[cmd]
    env = _bar_env(tmp_path)
    out = {}
    for mode in ("loud", "quiet"):
        words = [a.replace("{o}", mode) for a in args] + (["-q"] if mode == "quiet" else [])
        p = _cli(words, tmp_path, env=env)
        assert p.returncode in (0, EXIT_NOT_CONVERGED), (p.returncode, p.stderr)
        out[mode] = p
    assert label in out["loud"].stderr
    assert label not in out["quiet"].stderr and "━" not in out["quiet"].stderr
    assert out["loud"].returncode == out["quiet"].returncode
    same = [re.sub(r"\d+\.\d+ s\b", "T s", out[m].stdout.replace(m, "X")) for m in out]
    assert same[0] == same[1]                                 # the same result, timing aside


def test_a_long_sample_error_stays_one_line_on_a_narrow_terminal(tmp_path):
    # issue 21: `surfels sample` errors wrapped over 2-3 lines (a terminal-width console)
    np.save(tmp_path / "ball.npy", (np.linalg.norm(np.mgrid[:16, :16, :16] - 7.5, axis=0) < 5)
            .astype(float))
    env = dict(os.environ, COLUMNS="40", LINES="20")
    p = _cli(["sample", "ball.npy", "o.ply", "--iso", "0.5", "--size", "0.001", "-q"], tmp_path,
             env=env)
    err = [ln for ln in p.stderr.splitlines() if ln.strip() and ln != CACHE_MESSAGE]
    assert p.returncode == EXIT_FAILURE and len(err) == 1, p.stderr
    assert len(err[0]) > 120 and "more than the limit of 5,000,000" in err[0], err
    assert not (tmp_path / "o.ply").exists()
