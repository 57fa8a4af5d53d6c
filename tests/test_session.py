"""Session: numbered systems, focus, modes, transactions, nested scripts, history."""

from __future__ import annotations

import io

import numpy as np
import pytest

import surfels
from surfels.errors import NotBuiltError, ScriptError, ValidationError
from surfels.script import commands
from surfels.session import MacroSubmode, MorphMode, Session, register_command, register_saver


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


@pytest.fixture
def s(tmp_path):
    sess = Session(stdout=io.StringIO())
    sess.base_dir = tmp_path
    return sess


def test_initial_state(s):
    assert s.systems == {} and s.focus == 1
    assert s.morph_mode is MorphMode.OFF and s.macro_submode is MacroSubmode.EIGEN
    assert (s.grow, s.stretch, s.dynamics, s.paused) == (False, False, True, False)
    assert s.params == surfels.Params() and s.history == []
    assert s.particle_count() == 0


def test_particle_commands_add_to_the_focused_system(s):
    s.default_surface(1.0)
    s.focus_system(3)
    assert sorted(s.systems) == [1, 3] and s.systems[3].n == 0
    s.make_sphere(2.0, 1.0, (5, 0, 0))
    assert s.systems[1].n == 100 and s.systems[3].n > 0
    s.focus_system(1)
    idx = s.add_particle((0, 0, 5), None, 0.5)
    assert idx == 100 and s.systems[1].sizes[idx] == 0.5
    with pytest.raises(ValidationError):
        s.focus_system(0)


def test_animate_steps_every_system_with_progress(s):
    calls = []

    class Bar:
        def __init__(self, desc, total):
            calls.append(("open", desc, total))

        def __enter__(self):
            return self

        def __exit__(self, *a):
            return False

        def update(self, done):
            calls.append(done)

    s.progress_factory = Bar
    s.default_surface(1.0)
    s.focus_system(2)
    s.default_surface(1.0)
    s.focus_system(5)  # empty: nothing to step
    s.report_every = 1
    s.animate(4)
    assert s.simulation(1).iteration == 4 and s.simulation(2).iteration == 4
    assert calls[0] == ("open", "ANIMATE", 8) and calls[1:] == list(range(1, 9))
    calls.clear()
    s.report_every = 8  # the default: a report after every 8 steps and at each system's end
    s.animate(20)
    assert s.simulation(1).iteration == 24 and s.simulation(2).iteration == 24
    assert calls == [("open", "ANIMATE", 40), 8, 16, 20, 28, 36, 40]


def test_params_and_dynamics_reach_every_simulation(s):
    s.default_surface(1.0)
    sim = s.simulation(1)
    s.set_params(damping=3.0)
    assert sim.params.damping == 3.0 and s.params.damping == 3.0
    s.set_dynamics(False)
    assert sim.dynamics is False
    s.focus_system(2)
    s.default_surface(1.0)
    assert s.simulation(2).dynamics is False and s.simulation(2).params.damping == 3.0


def test_modes(s):
    s.set_morph_mode("mops_both")
    assert s.morph_mode is MorphMode.BOTH
    s.set_macro_submode(0)
    assert s.macro_submode is MacroSubmode.RIGID
    s.set_macro_submode("1")
    assert s.macro_submode is MacroSubmode.EIGEN
    with pytest.raises(ValidationError):
        s.set_morph_mode("MOPS_SOME")
    with pytest.raises(ValidationError):
        s.set_morph_target(2)
    s.focus_system(2)
    s.set_morph_target(2)
    assert s.morph_target == 2


def test_rotate_about_origin_or_center(s):
    s.add_particle((2, 0, 0), (1, 0, 0), 1.0)
    s.rotate((0, 0, 1), 90)
    assert np.allclose(s.system.positions, [[0, 2, 0]])
    s.rotate((0, 0, 1), 180, center=(0, 1, 0))
    assert np.allclose(s.system.positions, [[0, 0, 0]], atol=1e-12)
    assert np.allclose(s.system.normals, [[0, -1, 0]], atol=1e-12)


def test_highlight_all_none_and_delete(s):
    s.default_surface(1.0)
    assert s.highlight(s.system.positions[0], 0.0) == 1
    s.select_all()
    assert s.system.selected.all()
    s.select_none()
    assert not s.system.selected.any()
    assert s.delete_selected() == 0 and s.system.n == 100
    s.highlight((0, 0, 0), 3.0)
    k = int(s.system.selected.sum())
    assert 0 < k < 100
    assert s.delete_selected() == k and s.system.n == 100 - k
    assert np.all(np.linalg.norm(s.system.positions, axis=1) > 3.0)


def test_failing_command_restores_everything(s):
    s.run_string("DEFAULT s=1\nFOCUS 2\nMAKE_SPHERE s=1 RADIUS_EQUAL 3\nANIMATE 2\nSTOP")
    s.systems[2].selected[:5] = True
    before = s.snapshot()
    ids = {k: id(v) for k, v in s.systems.items()}

    def half_then_fail(sess, cmd):
        sess.system.positions += 1.0
        sess.system.remove([0, 1])
        sess.focus_system(7)
        sess.make_sphere(2.0, 1.0)
        sess.set_morph_mode("MOPS_BOTH")
        sess.go()
        sess.camera.orbit(30.0)
        sess.simulation(2).hooks.append(lambda sim: None)
        sess.animate(1)
        raise ValidationError("boom")

    register_command("HALFWAY", half_then_fail)
    try:
        with pytest.raises(ScriptError, match=r"<string>:2:3: HALFWAY: boom"):
            s.run_string("\n  HALFWAY")
    finally:
        commands.unregister_command("HALFWAY")
    assert s.snapshot() == before
    assert {k: id(v) for k, v in s.systems.items()} == ids  # same objects, old arrays
    assert s.simulation(2).system is s.systems[2] and s.simulation(2).hooks == []
    s.animate(1)  # still usable after a restore
    assert s.simulation(2).iteration == 3


def test_keyboard_interrupt_also_restores(s):
    s.default_surface(1.0)
    before = s.snapshot()

    def interrupted(sess, cmd):
        sess.default_surface(2.0)
        raise KeyboardInterrupt

    register_command("SLOW", interrupted)
    try:
        with pytest.raises(KeyboardInterrupt):
            s.execute("SLOW")
    finally:
        commands.unregister_command("SLOW")
    assert s.snapshot() == before


def test_not_built_commands_name_the_capability(s, monkeypatch):
    monkeypatch.setitem(commands.PLUGINS, "MORPH", "surfels._nothing_here:morph")
    with pytest.raises(NotBuiltError, match="MORPH: morphing .* not built yet") as info:
        s.execute("MORPH 10")
    assert isinstance(info.value, ScriptError) and info.value.line == 1
    # a module registered later makes it work, with the parsed arguments
    seen = []
    register_command("MORPH", lambda sess, cmd: seen.append(cmd.args))
    try:
        s.execute('MORPH "frames" 5')
    finally:
        commands.unregister_command("MORPH")
    assert seen == [{"file": "frames", "iterations": 5}]


def test_plugins_are_imported_lazily(s, monkeypatch, tmp_path):
    pkg = tmp_path / "plugmod_for_surfels.py"
    pkg.write_text("def smooth(session, cmd):\n    session.echo('smoothed %s' % cmd.args['positional'])\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(commands.PLUGINS, "SMOOTH", "plugmod_for_surfels:smooth")
    s.execute("SMOOTH 2 x")
    assert s.stdout.getvalue() == "smoothed [2, 'x']\n"
    monkeypatch.setitem(commands.PLUGINS, "SMOOTH", "plugmod_for_surfels:missing")
    with pytest.raises(NotBuiltError):
        s.execute("SMOOTH 2")


def test_file_formats_by_suffix(s, tmp_path):
    s.default_surface(1.0)
    with pytest.raises(NotBuiltError, match="a.obj"):
        s.execute('SAVE "a.obj"')
    with pytest.raises(ScriptError, match="SAVE does not write text points"):
        s.execute('SAVE "a.xyz"')     # a suffix surfels reads, with no writer
    with pytest.raises(ScriptError, match="SAVE does not write NIfTI"):
        s.execute('SAVE "a.nii"')     # a volume: no hint to sample it with VOLUME
    with pytest.raises(ScriptError, match="unknown file type '.qqq'"):
        s.execute('SAVE "a.qqq"')
    written = []
    register_saver(".xyz", lambda system, path: written.append((system.n, path)))
    try:
        s.execute('SAVE "a.xyz"')
    finally:
        from surfels.session import SAVERS
        SAVERS.pop(".xyz")
    assert written == [(100, tmp_path / "a.xyz")]
    s.focus = 9  # never created
    with pytest.raises(ScriptError, match="system 9 does not exist yet"):
        s.execute('SAVE "b.ply"')


def test_max_particles_guard(s):
    s.max_particles = 1000
    with pytest.raises(ScriptError, match="max_particles"):
        s.execute("MAKE_SPHERE s=0.1 RADIUS_EQUAL 10")
    with pytest.raises(ScriptError, match="max_particles"):
        s.execute("MAKE_TORUS 10 2 s=0.1")
    assert s.systems == {}


def test_nested_scripts_resolve_relative_paths(tmp_path):
    (tmp_path / "a" / "b").mkdir(parents=True)
    (tmp_path / "a" / "main.surf").write_text('SCRIPT "b/inner.surf"\nSAVE "main.ply"\n')
    (tmp_path / "a" / "b" / "inner.surf").write_text('DEFAULT s=1\nSAVE "inner.ply"\n')
    s = surfels.run_script(tmp_path / "a" / "main.surf")
    assert (tmp_path / "a" / "b" / "inner.ply").is_file()
    assert surfels.load(tmp_path / "a" / "main.ply").n == 100
    assert len(s.history) == 2 and str(tmp_path / "a" / "b" / "inner.surf") in s.history[0]


def test_script_cycles_are_errors(tmp_path):
    (tmp_path / "a.surf").write_text('DEFAULT s=1\nSCRIPT "b.surf"\n')
    (tmp_path / "b.surf").write_text('FOCUS 2\n\nSCRIPT "a.surf"\n')
    s = Session()
    with pytest.raises(ScriptError) as info:
        s.run_script(tmp_path / "a.surf")
    msg = str(info.value)
    assert "b.surf:3:1:" in msg and "a.surf -> b.surf -> a.surf" in msg
    assert s.systems == {1: s.systems[1]} and s.systems[1].n == 100  # line 1 stays done
    (tmp_path / "self.surf").write_text('SCRIPT "self.surf"\n')
    with pytest.raises(ScriptError, match="self.surf -> self.surf"):
        Session().run_script(tmp_path / "self.surf")


def test_failing_nested_script_rolls_back_the_whole_script_command(tmp_path):
    (tmp_path / "inner.surf").write_text('DEFAULT s=1\nSAVE "kept.ply"\nFOCUS 2\nLOAD "missing.ply"\n')
    s = Session()
    s.base_dir = tmp_path
    s.execute("MAKE_SPHERE s=1 RADIUS_EQUAL 2")
    before = s.snapshot()
    with pytest.raises(ScriptError, match=r"inner\.surf:4:1: LOAD"):
        s.execute('SCRIPT "inner.surf"')
    assert s.snapshot() == before
    assert surfels.load(tmp_path / "kept.ply").n == before.systems[1][0].n + 100


def test_quit_stops_nested_and_outer_scripts(tmp_path):
    (tmp_path / "inner.surf").write_text("DEFAULT s=1\nQUIT\nDEFAULT s=1\n")
    (tmp_path / "main.surf").write_text('SCRIPT "inner.surf"\nFOCUS 2\n')
    s = surfels.run_script(tmp_path / "main.surf")
    assert s.quit_requested and list(s.systems) == [1] and s.systems[1].n == 100
    s.run_string("FOCUS 3")  # a new run starts afresh
    assert 3 in s.systems


def test_particle_number_prints(s):
    s.run_string("PARTICLE NUMBER\nDEFAULT s=1\nPARTICLE NUMBER\nFOCUS 2\nPARTICLE NUMBER")
    assert s.stdout.getvalue().split() == ["0", "100", "0"]


def test_load_keeps_the_file_scale(s, tmp_path):
    src = surfels.sphere(2.0, 1.0)
    src.scale = 0.25
    surfels.save(src, tmp_path / "scaled.ply")
    s.execute('LOAD "scaled.ply"\nSAVE "again.ply"')
    assert s.system.scale == 0.25 and surfels.load(tmp_path / "again.ply").scale == 0.25
    s.execute("PARTICLE 1 0 0 s=1")  # world units -> model units of the system
    assert s.system.sizes[-1] == pytest.approx(4.0)
    assert np.allclose(s.system.positions[-1], [4.0, 0, 0])


def test_registrars_are_called_once_and_missing_ones_skipped(s, monkeypatch, tmp_path):
    mod = tmp_path / "registrar_for_surfels.py"
    mod.write_text(
        "CALLS = []\n"
        "def register():\n"
        "    from surfels.script.commands import register_command\n"
        "    from surfels.session import register_loader\n"
        "    import surfels\n"
        "    CALLS.append(1)\n"
        "    register_command('GREET', lambda session, cmd: session.echo('hi'))\n"
        "    register_loader('.pts', lambda path: surfels.particle((0, 0, 0)))\n")
    (tmp_path / "a.pts").write_text("x\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(commands, "REGISTRARS", ["surfels._nope:register", "registrar_for_surfels:missing",
                                                 "registrar_for_surfels:register"])
    s.execute('GREET\nLOAD "a.pts"\nGREET')
    import registrar_for_surfels
    assert registrar_for_surfels.CALLS == [1]
    assert s.stdout.getvalue() == "hi\nhi\n" and s.system.n == 1


def test_morph_systems(s):
    with pytest.raises(ValidationError, match="no particles"):
        s.morph_systems()
    s.execute("DEFAULT s=1\nFOCUS 3\nFOCUS 2\nMAKE_SPHERE s=1 RADIUS_EQUAL 2\nFOCUS 1")
    assert s.morph_systems() == (1, 2)          # the one other non-empty system
    s.execute("FOCUS 3\nDEFAULT s=1\nFOCUS 1")
    with pytest.raises(ValidationError, match="CORRESPOND TARGET"):
        s.morph_systems()
    s.execute("CORRESPOND TARGET 3")
    assert s.morph_systems() == (1, 3)
    s.execute("FOCUS 3\nHIGHLIGHT ALL\nPARTICLE DELETE\nFOCUS 1")
    with pytest.raises(ValidationError, match="target system 3 is empty"):
        s.morph_systems()                       # MORPH says the same (one rule)
    from surfels.script.handlers.morph import _pair

    with pytest.raises(ValidationError, match="target system 3 is empty"):
        _pair(s)                                # MORPH's pair is that rule


def test_degenerate_shapes_are_refused(s, monkeypatch):
    s.max_particles = 100_000
    with pytest.raises(ScriptError, match="max_particles"):
        s.execute("MAKE_TORUS 1e9 1e-9 s=1")   # tiny area but a huge ring
    import surfels.shapes as shapes

    def nan_torus(*a, **k):
        t = surfels.particle((0, 0, 0))
        t.positions[:] = np.nan   # what a broken generator could hand back
        return t

    monkeypatch.setattr(shapes, "torus", nan_torus)
    with pytest.raises(ScriptError, match="non-finite"):
        s.execute("MAKE_TORUS 4 1 s=1")
    assert s.systems == {}
