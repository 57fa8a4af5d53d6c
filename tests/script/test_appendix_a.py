"""Every command line of thesis Appendix A (tests/data/appendix_a.surf) parses, and every
one this package implements is executed with its effect checked."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

import surfels
from surfels.errors import NotBuiltError, ScriptError
from surfels.script import parse_file
from surfels.session import MacroSubmode, MorphMode, Session

DATA = Path(__file__).parents[1] / "data" / "appendix_a.surf"
COMMANDS = parse_file(DATA)
R05 = surfels.natural_spacing(0.5)  # r(0.5, 0.5)


def _nn_spacing(pos):
    d, _ = cKDTree(pos).query(pos, k=2)
    return float(np.median(d[:, 1]))


def test_every_appendix_a_command_is_in_the_data():
    names = {c.name for c in COMMANDS}
    expected = {"ANIMATE", "CAMERA RESET", "COMPUTE CORRESPONDENCE", "CORRESPOND",
                "CORRESPOND PARAMETERS", "DEFAULT", "DYNAMICS", "FOCUS", "HIGHLIGHT",
                "INTERPOLATION", "LOAD", "MAKE_TORUS", "MAKE_SPHERE", "MORPH", "PARTICLE",
                "PARTICLE NUMBER", "PARTICLE DELETE", "STOP", "GO", "QUIT", "ROTATE", "SAVE",
                "SCRIPT", "UI", "VISUALIZE", "VOLUME"}
    assert names == expected
    # both printed forms of the two-form commands are there
    assert sum(c.name == "MAKE_SPHERE" for c in COMMANDS) == 2
    assert sum(c.name == "MAKE_TORUS" for c in COMMANDS) == 2
    assert {c.args["normal"] is None for c in COMMANDS if c.name == "PARTICLE"} == {True, False}
    assert {c.args["file"] is None for c in COMMANDS if c.name == "MORPH"} == {True, False}
    modes = {c.args["mode"] for c in COMMANDS if c.name == "CORRESPOND"}
    assert modes == {m.value for m in MorphMode}


def _session(tmp_path, out=None):
    s = Session(stdout=out)
    s.base_dir = tmp_path
    return s


def _run(s, cmd, tmp_path):
    # the data file's relative names resolve against tmp_path
    s.execute(type(cmd)(cmd.name, cmd.args, cmd.text, cmd.file, cmd.line, cmd.column,
                        tmp_path, cmd.file_span))


def _check_animate(s, cmd, tmp):
    rng = np.random.default_rng(0)
    s.execute("DEFAULT s=1")
    s.system.positions += rng.normal(0, 0.05, s.system.positions.shape)
    s.execute("FOCUS 2")
    s.execute("DEFAULT s=1")
    before = {k: v.positions.copy() for k, v in s.systems.items()}
    e0 = s.simulation(1).energy()
    _run(s, cmd, tmp)
    for k in (1, 2):
        assert s.simulation(k).iteration == cmd.args["iterations"] == 10
    assert not np.allclose(before[1], s.systems[1].positions)  # it moved ...
    assert s.simulation(1).energy() < e0                       # ... downhill


def _check_camera_reset(s, cmd, tmp):
    home = s.camera.eye.copy()
    s.camera.orbit(40.0, 10.0)
    assert not np.allclose(s.camera.eye, home)
    _run(s, cmd, tmp)
    assert np.allclose(s.camera.eye, home)


def _check_correspond(s, cmd, tmp):
    s.morph_mode = MorphMode.OFF if cmd.args["mode"] != "MOPS_OFF" else MorphMode.BOTH
    _run(s, cmd, tmp)
    assert s.morph_mode == MorphMode(cmd.text.split()[1].upper())


def _check_correspond_parameters(s, cmd, tmp):
    word = cmd.text.split()[-1].upper()
    expect = {"EIGEN": MacroSubmode.EIGEN, "1": MacroSubmode.EIGEN,
              "RIGID": MacroSubmode.RIGID, "0": MacroSubmode.RIGID}[word]
    s.macro_submode = MacroSubmode.RIGID if expect is MacroSubmode.EIGEN else MacroSubmode.EIGEN
    _run(s, cmd, tmp)
    assert s.macro_submode is expect


def _check_default(s, cmd, tmp):
    _run(s, cmd, tmp)
    sys1 = s.systems[1]
    assert sys1.n == 100  # the thesis' 10 x 10 sheet
    assert np.all(sys1.sizes == 1.0)
    assert np.allclose(sys1.normals, [0, 0, 1])
    assert np.ptp(sys1.positions[:, 2]) < 1e-12
    assert _nn_spacing(sys1.positions) == pytest.approx(surfels.rest_spacing(1.0), rel=1e-6)


def _check_dynamics(s, cmd, tmp):
    s.execute("DEFAULT s=1")
    s.system.positions[0] += [0.4, 0.0, 0.3]   # out of rest: forces would act
    before = s.system.positions.copy()
    _run(s, cmd, tmp)
    on = cmd.args["on"]
    assert s.dynamics is on and s.simulation(1).dynamics is on
    s.execute("ANIMATE 5")
    moved = not np.allclose(before, s.system.positions)
    assert moved is on


def _check_focus(s, cmd, tmp):
    s.execute("DEFAULT s=1")
    _run(s, cmd, tmp)
    assert s.focus == 2 and s.systems[2].n == 0 and s.systems[1].n == 100
    s.execute("PARTICLE 0 0 0 s=1")
    assert s.systems[2].n == 1 and s.systems[1].n == 100


def _check_highlight(s, cmd, tmp):
    xs = np.array([0.0, 0.5, 1.0, 1.4, 1.6, 2.0])
    s.system.add(np.c_[xs, np.zeros(6), np.zeros(6)], np.tile([0, 0, 1.0], (6, 1)))
    s.system.selected[:] = [True, False, False, False, False, True]  # replaced by HIGHLIGHT
    _run(s, cmd, tmp)
    assert s.system.selected.tolist() == [False, True, True, True, False, False]


def _check_interpolation(s, cmd, tmp):
    attr = cmd.args["heuristic"].lower()
    setattr(s, attr, not cmd.args["on"])
    other = "stretch" if attr == "grow" else "grow"
    before_other = getattr(s, other)
    _run(s, cmd, tmp)
    assert getattr(s, attr) is cmd.args["on"] and getattr(s, other) is before_other


def _check_load(s, cmd, tmp):
    ref = surfels.sphere(3.0, 0.7, (1, 0, 0))
    surfels.save(ref, tmp / "sphere.ply")
    s.execute("PARTICLE 9 9 9 s=1")
    _run(s, cmd, tmp)
    assert s.system.n == ref.n + 1
    assert np.allclose(s.system.positions[1:], ref.positions, atol=1e-5)
    assert np.allclose(s.system.sizes[1:], 0.7, atol=1e-6)


def _check_make_torus(s, cmd, tmp):
    _run(s, cmd, tmp)
    a = cmd.args
    p = s.system.positions - np.array(a["center"])
    ring = np.hypot(p[:, 0], p[:, 1])
    tube = np.hypot(ring - a["major"], p[:, 2])
    assert np.allclose(tube, a["minor"], rtol=0.02)
    assert _nn_spacing(s.system.positions) == pytest.approx(R05, rel=0.10)
    assert np.all(s.system.sizes == 0.5)


def _check_make_sphere(s, cmd, tmp):
    _run(s, cmd, tmp)
    a = cmd.args
    d = np.linalg.norm(s.system.positions - np.array(a["center"]), axis=1)
    assert np.allclose(d, 4.0, rtol=0.02)
    assert _nn_spacing(s.system.positions) == pytest.approx(R05, rel=0.10)
    out = (s.system.positions - np.array(a["center"])) / d[:, None]
    assert np.all(np.einsum("ij,ij->i", out, s.system.normals) > 0.9)  # outward normals


def _check_particle(s, cmd, tmp):
    s.execute("PARTICLE 0 0 0 1 0 0 s=1")   # a neighbor with normal +x
    _run(s, cmd, tmp)
    sys1 = s.system
    assert sys1.n == 2
    assert np.allclose(sys1.positions[1], [1, 2, 3]) and sys1.sizes[1] == 0.5
    expected = cmd.args["normal"] or (1.0, 0.0, 0.0)  # no normal: the nearest particle's
    assert np.allclose(sys1.normals[1], expected)


def _check_particle_number(s, cmd, tmp):
    s.execute("MAKE_SPHERE s=1 RADIUS_EQUAL 3")
    n = s.system.n
    _run(s, cmd, tmp)
    assert s.stdout.getvalue().split() == [str(n)]


def _check_particle_delete(s, cmd, tmp):
    s.execute("DEFAULT s=1")
    keep = s.system.positions[s.system.positions[:, 0] > 0].copy()
    s.system.selected[:] = s.system.positions[:, 0] <= 0
    _run(s, cmd, tmp)
    assert np.array_equal(s.system.positions, keep) and not s.system.selected.any()


def _check_stop(s, cmd, tmp):
    _run(s, cmd, tmp)
    assert s.paused is True


def _check_go(s, cmd, tmp):
    s.paused = True
    _run(s, cmd, tmp)
    assert s.paused is False


def _check_quit(s, cmd, tmp):
    (tmp / "q.surf").write_text(f"DEFAULT s=1\n{cmd.text}\nFOCUS 3\nDEFAULT s=2\n")
    s.run_script(tmp / "q.surf")
    assert s.quit_requested and list(s.systems) == [1] and s.systems[1].n == 100


def _check_rotate(s, cmd, tmp):
    s.execute("PARTICLE 1 0 0 1 0 0 s=1")
    s.execute("PARTICLE 0 0 2 0 1 0 s=1")
    _run(s, cmd, tmp)
    assert np.allclose(s.system.positions, [[0, 1, 0], [0, 0, 2]], atol=1e-12)
    assert np.allclose(s.system.normals, [[0, 1, 0], [-1, 0, 0]], atol=1e-12)


def _check_save(s, cmd, tmp):
    s.execute("MAKE_SPHERE 1 2 3 s =0.5 RADIUS_EQUAL 4")
    s.system.normals[0] = [0, 0, 1]
    _run(s, cmd, tmp)
    back = surfels.load(tmp / "sphere.ply")
    assert back.n == s.system.n
    assert np.allclose(back.positions, s.system.positions, atol=1e-5)
    assert np.allclose(back.normals, s.system.normals, atol=1e-6)
    assert np.allclose(back.sizes, s.system.sizes)
    # and LOAD brings it back into a fresh system
    s.execute("FOCUS 2")
    _run(s, next(c for c in COMMANDS if c.name == "LOAD"), tmp)
    assert np.allclose(s.systems[2].positions, s.systems[1].positions, atol=1e-5)


def _check_script(s, cmd, tmp):
    (tmp / "setup.surf").write_text("DEFAULT s=1\nFOCUS 2\nMAKE_SPHERE s=1 RADIUS_EQUAL 3\n")
    _run(s, cmd, tmp)
    assert s.systems[1].n == 100 and s.systems[2].n > 0 and s.focus == 2


_CHECKS = {
    "ANIMATE": _check_animate, "CAMERA RESET": _check_camera_reset,
    "CORRESPOND": _check_correspond, "CORRESPOND PARAMETERS": _check_correspond_parameters,
    "DEFAULT": _check_default, "DYNAMICS": _check_dynamics, "FOCUS": _check_focus,
    "HIGHLIGHT": _check_highlight, "INTERPOLATION": _check_interpolation, "LOAD": _check_load,
    "MAKE_TORUS": _check_make_torus, "MAKE_SPHERE": _check_make_sphere,
    "PARTICLE": _check_particle, "PARTICLE NUMBER": _check_particle_number,
    "PARTICLE DELETE": _check_particle_delete, "STOP": _check_stop, "GO": _check_go,
    "QUIT": _check_quit, "ROTATE": _check_rotate, "SAVE": _check_save, "SCRIPT": _check_script,
}
_NOT_BUILT = {"COMPUTE CORRESPONDENCE": "correspondence", "MORPH": "morph",
              "UI": "user interface", "VISUALIZE": "morph frames", "VOLUME": "volume"}


@pytest.mark.parametrize("cmd", COMMANDS, ids=[f"{c.line}-{c.text}" for c in COMMANDS])
def test_appendix_a_line(cmd, tmp_path, unbuilt):
    s = _session(tmp_path, io.StringIO())
    if cmd.name in _CHECKS:
        _CHECKS[cmd.name](s, cmd, tmp_path)
        return
    assert cmd.name in _NOT_BUILT
    before = s.snapshot()
    with pytest.raises(NotBuiltError, match=_NOT_BUILT[cmd.name]) as info:
        _run(s, cmd, tmp_path)
    assert isinstance(info.value, ScriptError)
    assert (info.value.line, info.value.column) == (cmd.line, cmd.column)
    assert s.snapshot() == before
