"""Extension commands are checked when the script is parsed (issue 18, item 2): a misspelled
option on line 3 stops the script before line 1 runs, located FILE:LINE:COL at the option."""

from __future__ import annotations

import pytest

from surfels import Session
from surfels.errors import ScriptError
from surfels.script import commands, parse

PRELUDE = 'MAKE_SPHERE s=1 RADIUS_EQUAL 4\nSAVE "before.ply"\n'


def _stops_before_line_1(tmp_path, line: str, word: str, *also: str) -> ScriptError:
    """Run PRELUDE + ``line``: it must fail at parse time, write nothing, and name
    ``word`` at its own column (and the texts ``also`` in the message)."""
    s = Session()
    s.base_dir = tmp_path
    with pytest.raises(ScriptError) as info:
        s.run_string(PRELUDE + line + "\n", "t.surf")
    err = info.value
    assert not (tmp_path / "before.ply").exists(), "line 2 ran before the check"
    assert s.systems == {} and s.history == []
    assert (err.file, err.line) == ("t.surf", 3)
    assert err.column == line.index(word) + 1, (line, str(err))
    assert str(err).startswith(f"t.surf:3:{err.column}: ")
    for text in (word, *also):
        assert text in str(err)
    return err


@pytest.mark.parametrize("line, word", [
    ("CLAMP 0 0 4 RADUIS 2 TO 0 0 5 STEPS 3", "RADUIS"),
    ("CLAMP 0 0 4 RADIUS 2 TO 0 0 5 STEPS 3 TRUN 1 0 0 ANGLE 5", "TRUN"),
    ("CLAMP 0 0 4 RADIUS 2 TO 0 0 5 STEPS 3 ANGLE=x", "x"),  # located at the value
])
def test_clamp(tmp_path, line, word):
    _stops_before_line_1(tmp_path, line, word, "CLAMP")


@pytest.mark.parametrize("steps", ["2.5", "0"])
def test_clamp_steps_must_be_whole(tmp_path, steps):
    line = f"CLAMP 0 0 4 RADIUS 2 TO 0 0 5 STEPS {steps}"
    _stops_before_line_1(tmp_path, line, "STEPS", "STEPS must be a whole number >= 1")


@pytest.mark.parametrize("line, word", [
    ("PUSH_SPHERE 0 0 4 RADIUS 1 TO 0 0 3 STPES 4", "STPES"),
    ("GROW_SPHERE 0 0 4 RADIUS 1 TO 0 0 3 STEPS 2 sz=0.5", "sz"),
    ("SELECT_SPHERE 0 0 4 RADIUS 1 TOO 0 0 3", "TOO"),
    ("CUT 0 0 0 TO 1 1 1 DEPHT 2", "DEPHT"),
    ("DRAG 1 0 0 STEP 3", "STEP"),
    ("HEAT SPRED 2", "SPRED"),
    ("COOL AL", "AL"),
    ("SELECT ALLL", "ALLL"),
    ("ORIENT NOW", "NOW"),
    ("RELEASE ALL", "ALL"),
])
def test_the_tools(tmp_path, line, word):
    _stops_before_line_1(tmp_path, line, word, line.split()[0])


@pytest.mark.parametrize("line, missing", [
    ("PUSH_SPHERE 0 0 4 RADIUS 1 TO 0 0 3", "STEPS n is required"),
    ("GROW_SPHERE 0 0 4 RADIUS 1 TO 0 0 3 STEPS 2", "s=<size> is required"),
    ("CLAMP 0 0 4 TO 0 0 5 STEPS 3", "RADIUS r is required"),
    ("CUT 0 0 0 UP 0 0 1", "TO x y z is required"),
    ("SELECT_SPHERE 0 0 4 RADIUS 1 TO 0 0 3", "STEPS n is required"),
    ("SELECT", "say ALL or NONE"),
])
def test_a_tool_missing_a_required_keyword_stops_before_line_1(tmp_path, line, missing):
    _stops_before_line_1(tmp_path, line, line.split()[0], missing)


@pytest.mark.parametrize("line, word", [
    ('MESH "bunny.obj" sz=2', "sz"),
    ('MESH "bunny.obj" s=-1', "s"),
    ('MESH "bunny.obj" hetero=x', "hetero"),
])
def test_mesh(tmp_path, line, word):
    _stops_before_line_1(tmp_path, line, word, "MESH")


@pytest.mark.parametrize("line", ['MESH "bunny.obj" s=1 iterations=2.5', 'MESH "a.obj" "b.obj"'])
def test_mesh_arguments_located_at_the_command(tmp_path, line):
    _stops_before_line_1(tmp_path, line, "MESH")


@pytest.mark.parametrize("line, word", [
    ('RENDER "a.png" colr=size', "colr"),
    ('RENDER "a.png" supersample=0', "supersample"),
    ('RENDER "a.png" projection=fisheye', "projection"),
    ('RENDER "a.png" mesh_mode=solid', "mesh_mode"),
    ('RENDER "a.png" mesh=maybe', "mesh"),
    ('RENDER "a.png" disc_scale=0', "disc_scale"),
    ('RENDER "a.png" size="10by4"', "size"),
])
def test_render(tmp_path, line, word):
    _stops_before_line_1(tmp_path, line, word, "RENDER")
    assert not (tmp_path / "a.png").exists()


def test_render_of_a_file_that_is_not_a_png_stops_before_line_1(tmp_path):
    _stops_before_line_1(tmp_path, 'RENDER "a.jpg"', "RENDER", "writes a .png")


def test_triangulate(tmp_path):
    _stops_before_line_1(tmp_path, "TRIANGULATE now", "now", "TRIANGULATE")


def test_good_commands_pass_their_checks(tmp_path):
    """The checks refuse only what is wrong: every family parses when written right."""
    text = "\n".join([
        "CLAMP 0 0 4 RADIUS 2 TO 0 0 5 STEPS 3 TURN 1 0 0 ANGLE 5",
        "PUSH_SPHERE 0 0 4 RADIUS 1 TO 0 0 3 STEPS 4", "SELECT_SPHERE 0 0 4 RADIUS 1",
        "GROW_SPHERE 0 0 4 RADIUS 1 TO 0 0 3 STEPS 2 s=0.5", "CUT 0 0 0 TO 1 1 1 DEPTH 2",
        "DRAG 1 0 0 STEPS 3", "HEAT SPREAD 2", "COOL ALL", "SELECT NONE", "RELEASE",
        'MESH "bunny.obj" s=2 20 hetero=0.1', 'RENDER "a.png" size="64x48" supersample=2.0',
        "TRIANGULATE", "GROW_PARTICLES 2", "STRETCH_PARTICLES", "GROW_SIZE PARENT"])
    names = [c.name for c in parse(text, "t.surf", tmp_path)]
    assert names == [line.split()[0] for line in text.splitlines()]


def test_every_built_in_extension_command_has_a_parse_time_check():
    commands.load_registrars()
    built_in = {name for name, fn in commands.COMMANDS.items()
                if " " not in name and fn.__module__.startswith(("surfels.script.handlers",
                                                                "surfels.tools"))}
    assert {"CLAMP", "PUSH_SPHERE", "MESH", "RENDER", "TRIANGULATE"} <= built_in
    unchecked = {name for name in built_in if commands.check_for(name) is None}
    assert unchecked == set()


def test_a_registered_command_s_check_runs_at_parse_time(tmp_path, monkeypatch):
    ran = []

    def check(cmd):
        if "bad" in cmd.args["options"]:
            raise cmd.error_at("bad", "SMOOTHEN: no option bad=")

    monkeypatch.setitem(commands.COMMANDS, "SMOOTHEN", lambda s, c: ran.append(c))
    monkeypatch.setitem(commands.CHECKS, "SMOOTHEN", check)
    s = Session()
    s.base_dir = tmp_path
    s.run_string("SMOOTHEN 3 good=1\n", "t.surf")
    assert len(ran) == 1
    _stops_before_line_1(tmp_path, "SMOOTHEN 3 bad=1", "bad")
    assert len(ran) == 1


def test_register_command_keeps_or_drops_the_check(monkeypatch):
    monkeypatch.setattr(commands, "COMMANDS", dict(commands.COMMANDS))
    monkeypatch.setattr(commands, "CHECKS", dict(commands.CHECKS))
    monkeypatch.setattr(commands, "HELP", dict(commands.HELP))

    def check(cmd):
        return None

    commands.register_command("SMOOTHEN", lambda s, c: None, check=check)
    assert commands.check_for("SMOOTHEN") is check
    commands.register_command("SMOOTHEN", lambda s, c: None)  # a new handler, no check
    assert commands.check_for("SMOOTHEN") is None
    commands.unregister_command("SMOOTHEN")
    assert "SMOOTHEN" not in commands.CHECKS


@pytest.mark.parametrize("line, word", [
    ("GROW_PARTICLES 2 sz=2", "sz"),
    ("GROW_PARTICLES 0", "GROW_PARTICLES"),
    ("STRETCH_PARTICLES 2 FAST", "STRETCH_PARTICLES"),
    ("GROW_SIZE s=-1", "GROW_SIZE: s must be > 0, got -1"),
    ("GROW_SIZE s=0", "GROW_SIZE: s must be > 0, got 0"),
    ("GROW_PARTICLES 2 s=-1", "GROW_PARTICLES: s (the growth size) must be > 0, got -1"),
])
def test_the_growth_commands_stop_before_line_1_too(tmp_path, line, word):
    s = Session()
    s.base_dir = tmp_path
    with pytest.raises(ScriptError) as info:
        s.run_string(PRELUDE + line + "\n", "t.surf")
    assert info.value.line == 3, info.value
    assert word in str(info.value) and "grow: " not in str(info.value), info.value
    assert not (tmp_path / "before.ply").exists()


@pytest.mark.parametrize("line, col, text", [
    ("PUSH_SPHERE 0 0 5 RADIUS -5 TO 0 0 0 STEPS 10", 19, "RADIUS must be > 0"),
    ("CUT 0 0 0 TO 0 0 1 DEPTH -1", 20, "DEPTH must be > 0"),
    ("CUT 0 0 0 TO 0 0 1 GAP -1", 20, "GAP must be >= 0"),
    ("GROW_SPHERE 0 0 5 RADIUS 2 TO 0 0 0 STEPS 3 s=-1", 45, "s must be > 0"),
    ('RENDER "x.png" color=rainbow', 16, "unknown color attribute 'rainbow'"),
])
def test_a_bad_value_is_located_at_its_keyword(tmp_path, line, col, text):
    s = Session()
    s.base_dir = tmp_path
    with pytest.raises(ScriptError) as info:
        s.run_string("MAKE_SPHERE s=1 RADIUS_EQUAL 4\n" + line + "\n", "t.surf")
    assert (info.value.line, info.value.column) == (2, col) and text in str(info.value), info.value
