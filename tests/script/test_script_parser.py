"""The grammar: spellings the thesis allows, and located, explanatory errors."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from surfels.errors import ScriptError
from surfels.script import parse, parse_file


def one(text):
    cmds = parse(text, "t.surf")
    assert len(cmds) == 1
    return cmds[0]


@pytest.mark.parametrize("spelling", ["s=1", "s =1", "s= 1", "s = 1", "S=1", "SIZE = 1",
                                      "size=1", "s=1.0", "s=+1", "s=1e0", "s=10e-1"])
def test_size_option_spellings(spelling):
    c = one(f"DEFAULT {spelling}")
    assert c.name == "DEFAULT" and c.args["size"] == 1.0


@pytest.mark.parametrize("text", ["make_sphere s=.5 radius_equal 4", "MAKE_SPHERE s = 0.5 RADIUS_EQUAL 4",
                                  "Make_Sphere S =0.5 Radius_Equal 4.0",
                                  "  MAKE_SPHERE\ts=0.5   RADIUS_EQUAL\t4  # comment"])
def test_keywords_case_insensitive_and_spacing(text):
    c = one(text)
    assert c.args == {"center": (0.0, 0.0, 0.0), "size": 0.5, "radius": 4.0}


def test_ints_where_floats_and_negative_numbers():
    c = one("MAKE_TORUS 4 1 -1 2 -3 SIZE = 1")
    assert c.args["center"] == (-1.0, 2.0, -3.0)
    assert all(isinstance(v, float) for v in c.args["center"])
    assert one("ROTATE AXIS 0 0 1 ANGLE -45").args["angle"] == -45.0


def test_comments_blank_lines_and_crlf():
    text = "# header\r\n\r\n   \nDEFAULT s=1 # trailing\r\n# only a comment\nANIMATE 3\n\n"
    cmds = parse(text, "t.surf")
    assert [c.name for c in cmds] == ["DEFAULT", "ANIMATE"]
    assert [(c.line, c.column) for c in cmds] == [(4, 1), (6, 1)]
    assert cmds[0].text == "DEFAULT s=1"
    assert parse("", "t.surf") == [] and parse("# nothing\n\n", "t.surf") == []
    assert len(parse("ANIMATE 1", "t.surf")) == 1  # no final newline


def test_strings_keep_spaces_and_hash():
    c = one('SAVE "my dir/a #1.ply"')
    assert c.args["file"] == "my dir/a #1.ply"


def test_relative_paths_resolve_against_base_dir(tmp_path):
    c = parse('LOAD "x/a.ply"', "s.surf", tmp_path)[0]
    assert c.path() == tmp_path / "x" / "a.ply"
    abs_file = tmp_path / "b.ply"
    assert parse(f'LOAD "{abs_file}"', "s.surf", Path("/elsewhere"))[0].path() == abs_file
    assert c.replayable_text() == f'LOAD "{tmp_path / "x" / "a.ply"}"'


def test_parse_file_resolves_against_its_folder(tmp_path):
    (tmp_path / "sub").mkdir()
    f = tmp_path / "sub" / "a.surf"
    f.write_text('SAVE "out.ply"\n')
    assert parse_file(f)[0].path() == tmp_path / "sub" / "out.ply"


LOC = re.compile(r"^t\.surf:(\d+):(\d+): ")


@pytest.mark.parametrize("text, line, col, fragments", [
    ("DEFAULT s=1\nANIMATE\n", 2, 8, ["ANIMATE", "end of line", "a number"]),
    ("MAKE_SPHERE s=1 RADIUS 4", 1, 17, ["'RADIUS'", "RADIUS_EQUAL"]),
    ("ANIMATE 10.5.3", 1, 9, ["'10.5.3'", "a number"]),
    ("LOAD 'x.ply'", 1, 6, ["'x.ply'", "double-quoted"]),
    ("RENDER x.png", 1, 9, ["'.png'", 'a file name is a double-quoted string: RENDER "x.png"']),
    ("SAVE out/m.obj", 1, 6, ['SAVE "out/m.obj"']),
    ("FOCUS 1 2", 1, 9, ["'2'", "end of line"]),
    ("\n\n  MAKE_SPHER s=1 RADIUS_EQUAL 4", 3, 3, ["unknown command 'MAKE_SPHER'", "MAKE_SPHERE"]),
    ("FROB (", 1, 1, ["unknown command 'FROB'", "ANIMATE"]),
    ("ANIMATE 2.5", 1, 9, ["whole number", "'2.5'"]),
    ("FOCUS 0", 1, 7, [">= 1"]),
    ("DEFAULT s=-1", 1, 11, ["> 0"]),
    ("DEFAULT s=0", 1, 11, ["> 0"]),
    ("DEFAULT s=1e999", 1, 11, ["out of range"]),
    ("DEFAULT s 1", 1, 11, ["'='"]),
    ("DYNAMICS ON", 1, 10, ["'ON'", "MOPS_ON", "MOPS_OFF"]),
    ("CORRESPOND PARAMETERS MOPS_MACRO 2", 1, 34, ["EIGEN", "RIGID"]),
    ("MAKE_TORUS 4 1 SIZE = 0.5 7", 1, 27, ["'7'", "end of line"]),
    ("MAKE_TORUS 4 -1 SIZE = 0.5", 1, 14, ["minor radius must be > 0"]),
    ("MAKE_SPHERE 1 2 s=1 RADIUS_EQUAL 3", 1, 17, ["'s'", "a number"]),
    ("ROTATE AXIS 0 0 0 ANGLE 3", 1, 13, ["axis"]),
    ("PARTICLE 1 2 3 0 0 0 s=1", 1, 16, ["normal"]),
    ("VOLUME \"v.nii\" s=1 2 0.5 10", 1, 20, ["homogeneous", "heterogeneous"]),
    ("PHYSICS dampin = 3", 1, 9, ["dampin", "damping"]),
    ('SAVE ""', 1, 6, ["empty file name"]),
    ('LOAD "x.ply', 1, 6, ["double-quoted"]),
    ("ANIMATE 3 # fine\nQUIT now", 2, 6, ["'now'", "end of line"]),
])
def test_errors_are_located_and_explain(text, line, col, fragments):
    with pytest.raises(ScriptError) as info:
        parse(text, "t.surf")
    err = info.value
    msg = str(err)
    m = LOC.match(msg)
    assert m, msg
    assert (int(m.group(1)), int(m.group(2))) == (line, col) == (err.line, err.column), msg
    assert err.file == "t.surf"
    for f in fragments:
        assert f in msg, (f, msg)
    assert "\n" not in msg


def test_binary_and_missing_files(tmp_path):
    with pytest.raises(ScriptError, match="no such script file"):
        parse_file(tmp_path / "nope.surf")
    b = tmp_path / "bin.surf"
    b.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(ScriptError):
        parse_file(b)
    (tmp_path / "nul.surf").write_text("ANIMATE 1\n\x00\n")
    with pytest.raises(ScriptError, match=r"nul\.surf:2: .*NUL"):
        parse_file(tmp_path / "nul.surf")


def test_extension_commands_parse_once_registered():
    from surfels.script import register_command, unregister_command

    with pytest.raises(ScriptError, match="unknown command 'SMOOTH'"):
        parse("SMOOTH 3", "t.surf")
    register_command("smooth", lambda s, c: None, help="SMOOTH <n>")
    try:
        c = one('SMOOTH 3 0.5 s=1 mode = fast "f.ply" ALL size="x"')
        assert c.name == "SMOOTH"
        assert c.args["positional"] == [3, 0.5, "f.ply", "ALL"]
        assert isinstance(c.args["positional"][0], int)
        assert c.args["options"] == {"s": 1, "mode": "fast", "size": "x"}
    finally:
        unregister_command("SMOOTH")
    with pytest.raises(ScriptError, match="unknown command"):
        parse("SMOOTH 3", "t.surf")


def test_documented_extensions_parse():
    assert one("HIGHLIGHT ALL").name == "HIGHLIGHT ALL"
    assert one("highlight none").name == "HIGHLIGHT NONE"
    assert one("ROTATE AXIS 1 0 0 ANGLE 30 CENTER 1 2 3").args["center"] == (1.0, 2.0, 3.0)
    assert one("CORRESPOND TARGET 2").args == {"system": 2}
    seed = one("CORRESPOND SEED 4 7 SWEEP 1 0 0 0 1 0").args
    assert seed == {"source": 4, "destination": 7, "sweep_source": (1.0, 0.0, 0.0),
                    "sweep_destination": (0.0, 1.0, 0.0)}
    assert one("CORRESPOND SEED 4 7").args["sweep_source"] is None
    assert one("PHYSICS damping = 1.5 dt=0.02").args == {"params": {"damping": 1.5, "dt": 0.02}}
    assert one("PARTICLE 1 2 3 s=1").args["normal"] is None
