"""The script runner under bad or big input (issue 21): a BOM, deep nesting, huge integers,
the line cache agreeing with lark, undo at the cost of what a command changes."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from surfels.errors import ScriptError
from surfels.script.parser import _Builder, _lark, parse
from surfels.session import MAX_SCRIPT_DEPTH, Session


def _full(text: str, file: str = "<s>"):
    """The commands of the full lark parse (what the line cache must reproduce)."""
    tree = _lark().parse(text + "\n")
    builder = _Builder(text, file, Path.cwd())
    return [builder.command(st) for st in tree.children]


def test_a_utf8_bom_is_accepted(tmp_path):
    # issue 21: "unknown command '\ufeffDEFAULT'"
    (tmp_path / "b.surf").write_bytes("\ufeffDEFAULT s=1\nPARTICLE NUMBER\n".encode("utf-8"))
    out = io.StringIO()
    s = Session(stdout=out)
    s.run_script(tmp_path / "b.surf")
    assert s.particle_count() == 100 and out.getvalue().split() == ["100"]


def test_nesting_deeper_than_the_limit_is_an_error_not_a_recursion_error(tmp_path):
    # issue 21: 243 nested SCRIPTs raised RecursionError
    for k in range(250):
        (tmp_path / f"s{k}.surf").write_text(f'SCRIPT "s{k + 1}.surf"\n' if k < 249 else
                                             "DEFAULT s=1\n")
    s = Session()
    with pytest.raises(ScriptError, match=f"deeper than {MAX_SCRIPT_DEPTH}") as e:
        s.run_script(tmp_path / "s0.surf")
    assert e.value.line == 1 and s.systems == {}  # the whole chain was undone
    for k in range(MAX_SCRIPT_DEPTH - 1):  # one level short of the limit runs
        (tmp_path / f"t{k}.surf").write_text(f'SCRIPT "t{k + 1}.surf"\n')
    (tmp_path / f"t{MAX_SCRIPT_DEPTH - 1}.surf").write_text("DEFAULT s=1\n")
    s.run_script(tmp_path / "t0.surf")
    assert s.particle_count() == 100


def test_a_folder_given_to_script_or_load_is_named_a_folder(tmp_path):
    # issue 21: a directory passed to LOAD / SCRIPT reported "no such file"
    (tmp_path / "d.ply").mkdir()
    (tmp_path / "d.surf").mkdir()
    s = Session()
    s.base_dir = tmp_path
    for text in ('LOAD "d.ply"', 'SCRIPT "d.surf"'):
        with pytest.raises(ScriptError, match="is a folder"):
            s.run_string(text)


@pytest.mark.parametrize("text", ["FOCUS " + "9" * 5000, "ANIMATE " + "1" * 19,
                                  "PARTICLE NUMBER\nGROW_PARTICLES " + "7" * 30])
def test_integers_beyond_18_digits_are_out_of_range(text):
    # issue 21: FOCUS with a 5,000-digit integer raised ValueError
    with pytest.raises(ScriptError, match="out of range"):
        parse(text)


SCRIPTS = [
    "DEFAULT s=1\nPARTICLE 1 2 3 s=0.5\nparticle 1 2.5 -3e2 0 0 1 S = 2\n# c\n\nFOCUS 2",
    'MAKE_SPHERE 1 2 3 s =0.5 RADIUS_EQUAL 4\nSAVE "a b.ply"\nLOAD "a b.ply"\nQUIT',
    "PHYSICS damping = 1.5 dt=0.02\nHIGHLIGHT 0 0 0 SIZE = 1\n\tCORRESPOND EPS .05\r\n",
    "PUSH_SPHERE 0 0 4 RADIUS 3 TO 0 0 1.5 STEPS 50\nCUT 0.3 -20 0 TO 0.3 20 0 GAP 1\nSELECT ALL",
    "MAKE_TORUS 4 1 SIZE = 1\nMAKE_TORUS 4 1 2 3 4 SIZE = 1\nROTATE AXIS 0 0 1 ANGLE 90 CENTER 1 2 3",
]


@pytest.mark.parametrize("text", SCRIPTS)
def test_the_line_cache_builds_what_lark_builds(text):
    assert parse(text, "<s>", Path.cwd()) == _full(text)
    assert parse(text, "<s>", Path.cwd()) == _full(text)  # and again, from the cache


@pytest.mark.parametrize("text,where", [
    ("DEFAULT s=1\nMAKE_SPHERE s=1 RADIUS 4\nFOCUS 0", "2:17"),    # syntax error first
    ("FOCUS 0\nDEFAULT s=1\nMAKE_SPHERE s=1 RADIUS 4", "3:17"),    # ... even after a value error
    ("DEFAULT s=1\nFOCUS 0\nFOCUS -1", "2:7"),                      # the first value error
    ("DEFAULT s=1\nBOGUS 3", "2:1"), ("DEFAULT s=1\nPARTICLE 1 2 3 s=1.2.3", "2:"),
])
def test_errors_through_the_line_cache_are_those_of_the_full_parse(text, where):
    with pytest.raises(ScriptError) as fast:
        parse(text, "x.surf")
    assert f"x.surf:{where}" in str(fast.value)
    try:
        _full(text, "x.surf")
    except Exception as exc:  # noqa: BLE001 - lark's own error or the builder's
        if isinstance(exc, ScriptError):
            assert str(exc) == str(fast.value)


def test_a_failing_cheap_command_restores_exactly_and_cheaply():
    s = Session()
    s.run_string("DEFAULT s=1\nFOCUS 2\nMAKE_SPHERE s=1 RADIUS_EQUAL 3\nHIGHLIGHT ALL")
    before = s.snapshot()
    arrays = s.systems[2].positions
    for bad in ("PARTICLE 1e13 0 0 s=1", "PARTICLE 0 0 0 s=1e-9", 'LOAD "nope.ply"',
                "PHYSICS dt = 5", "MAKE_SPHERE s=1e-5 RADIUS_EQUAL 0.1"):
        with pytest.raises(ScriptError):
            s.run_string(bad)
        assert s.snapshot() == before
    assert s.systems[2].positions is arrays  # undone by reference: nothing was copied


def test_appends_after_an_undone_append_keep_every_row_right():
    s = Session()
    s.run_string("PARTICLE 0 0 0 0 0 1 s=1\nPARTICLE 1 0 0 0 0 1 s=1")
    with pytest.raises(ScriptError):
        s.run_string("PARTICLE 2 0 0 0 0 1 s=1\nPARTICLE 3 0 0 0 0 1 s=1e-9")  # 2nd fails
    s.run_string("PARTICLE 5 0 0 0 0 1 s=1")
    assert s.system.positions[:, 0].tolist() == [0.0, 1.0, 2.0, 5.0]
    assert s.history[-1] == "PARTICLE 5 0 0 0 0 1 s=1" and len(s.history) == 4


def test_runner_cost_per_line_does_not_grow_with_the_script(monkeypatch):
    # the runner was quadratic (a full snapshot per command): count what each command records
    records = {"owned": 0, "refs": 0, "scalars": 0, "focused": 0}
    real = {name: getattr(Session, name) for name in ("_snapshot", "_scalar_record", "_focused_record")}

    def snapshot(self, owned, camera=True):
        records["owned" if owned else "refs"] += 1
        return real["_snapshot"](self, owned, camera)

    def scalars(self):
        records["scalars"] += 1
        return real["_scalar_record"](self)

    def focused(self):
        records["focused"] += 1
        return real["_focused_record"](self)

    monkeypatch.setattr(Session, "_snapshot", snapshot)
    monkeypatch.setattr(Session, "_scalar_record", scalars)
    monkeypatch.setattr(Session, "_focused_record", focused)
    s = Session(stdout=io.StringIO())
    s.run_string("\n".join(f"PARTICLE {i} 0 0 0 0 1 s=1\nPARTICLE NUMBER\nFOCUS 1" for i in range(2000)))
    assert s.particle_count() == 2000
    # PARTICLE records the focused system's array references, FOCUS the flags, PARTICLE
    # NUMBER nothing: none of them copies an array or looks at another system
    assert records == {"owned": 0, "refs": 0, "scalars": 2000, "focused": 2000}
    s.run_string("ANIMATE 1")
    assert records["owned"] == 1


def test_the_o1_particle_path_adds_what_the_general_path_adds():
    # PARTICLE in a non-empty system checks in Python floats and appends one row; a
    # ParticleSystem built from the same rows (numpy checks, normalize_rows) must match
    from surfels.system import ParticleSystem

    rows = [((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 1.0), ((1.5, -2, 3e2), (1, 2, 3), 0.5),
            ((1e-3, 4.0, 0.25), (0.0, 0.0, 1.0000005), 2.0), ((7, 7, 7), (3e-5, -2e-7, 0), 1.0),
            ((2.0, 2.0, 0.0), None, 1.0), ((9.0, 0.0, 1.0), (1e149, 1e149, 0), 1e-3)]
    s = Session(stdout=io.StringIO())
    for pos, normal, size in rows:
        s.add_particle(pos, normal, size)
    placed = np.array([r[0] for r in rows[:4]], dtype=float)
    nearest = int(np.argmin(((placed - rows[4][0]) ** 2).sum(1)))  # whose normal row 4 takes
    normals = [n if n is not None else rows[nearest][1] for _, n, _ in rows]
    expect = ParticleSystem([r[0] for r in rows], normals, [r[2] for r in rows])
    for name in ParticleSystem._ARRAYS:
        assert np.array_equal(getattr(s.system, name), getattr(expect, name)), name
    assert s.system.size_range() == (1e-3, 2.0)


@pytest.mark.parametrize("bad", ["PARTICLE 0 0 0 0 0 1 s=1e-5", "PARTICLE 1e13 0 0 0 0 1 s=1",
                                 "PARTICLE 0 0 0 1e-13 0 0 s=1"])
def test_the_o1_particle_path_leaves_refusals_to_the_general_path(bad):
    s = Session()
    s.run_string("PARTICLE 0 0 0 0 0 1 s=1")
    with pytest.raises(ScriptError, match="ratio of 1e\\+05|coordinate limit|no direction"):
        s.run_string(bad)
    assert s.particle_count() == 1
    from surfels.errors import ValidationError

    nan = float("nan")
    for pos, normal, size in [((0, nan, 0), None, 1.0), ((0, 1, 2), (0, 1, nan), 1.0),
                              ((0, 1, 2), None, nan), ((1, 2, float("inf")), (0, 0, 1), 1.0)]:
        with pytest.raises(ValidationError):  # the Python API: NaN after the first place too
            s.add_particle(pos, normal, size)
    assert s.particle_count() == 1 and np.isfinite(s.system.positions).all()


def test_an_interrupted_scalar_command_puts_its_flags_and_new_system_back(monkeypatch):
    s = Session()
    s.run_string("DEFAULT s=1\nANIMATE 1")
    before = s.snapshot()

    def interrupted(self, *args, real=Session.focus_system):
        real(self, *args)
        self.grow = self.dynamics = False
        self.simulations[1].dynamics = False
        self.params = self.params.replace(damping=3.0)   # and every simulation's
        raise KeyboardInterrupt

    monkeypatch.setattr(Session, "focus_system", interrupted)
    with pytest.raises(KeyboardInterrupt):
        s.run_string("FOCUS 7")
    assert 7 not in s.systems and s.snapshot() == before
    assert s.simulations[1].dynamics and s.params.damping == 2.0
    assert s.simulations[1].params is s.params


def test_a_builtin_word_given_another_handler_gets_a_full_undo():
    # the light undo of HIGHLIGHT ALL trusts the built-in handler not to write into arrays
    from surfels.session import register_command
    from surfels.script.commands import BUILTIN_COMMANDS

    def writes_then_fails(session, command):
        session.system.positions[:] = 0.0
        raise command.error("failed on purpose")

    s = Session()
    s.run_string("DEFAULT s=1")
    before = s.snapshot()
    register_command("HIGHLIGHT ALL", writes_then_fails)
    try:
        with pytest.raises(ScriptError, match="on purpose"):
            s.run_string("HIGHLIGHT ALL")
    finally:
        register_command("HIGHLIGHT ALL", BUILTIN_COMMANDS["HIGHLIGHT ALL"])
    assert s.snapshot() == before


def test_physics_reuses_a_validated_params_only_for_the_same_change():
    s = Session()
    s.run_string("PHYSICS damping = 1.5\nPHYSICS damping = 2\nPHYSICS damping = 1.5")
    assert s.params.damping == 1.5
    with pytest.raises(Exception, match="damping"):
        s.set_params(damping=True)  # equal to 1 as a key, but not a number Params takes
    s.set_params(damping=1)
    with pytest.raises(Exception, match="damping"):
        s.set_params(damping=True)


def test_extend_appends_in_place_and_keeps_old_arrays():
    from surfels.system import ParticleSystem

    s = ParticleSystem.empty()
    views = []
    for i in range(300):
        s.add([[float(i), 0, 0]], [[0, 0, 1.0]])
        views.append(s.positions)
    assert s.positions[:, 0].tolist() == list(map(float, range(300)))
    assert views[10].shape == (11, 3) and views[10][-1, 0] == 10.0  # old views unchanged
    assert len({id(v.base) for v in views}) < 20  # the rows went into a few doubling buffers
    assert np.shares_memory(views[-1], views[-2])


# ------------------------------------------------------ the issue's reproducers, as scripts
def _far_ply(path, x, size=1.0):
    path.write_text("ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                    f"property float z\nproperty float size\nend_header\n{x} 0 0 {size}\n0 0 0 1\n")


@pytest.mark.timeout(300)
@pytest.mark.parametrize("text,match", [
    ("PARTICLE 1e308 0 0 s=1e308\nHIGHLIGHT ALL\nHEAT", "coordinate limit"),  # was a segfault
    ('LOAD "far.ply"\nANIMATE 1', "coordinate limit"),                         # 1e20: segfault
    ('LOAD "tiny.ply"\nANIMATE 1', "sizes must be"),                           # 1e-38 sizes
    ("MAKE_SPHERE s=1 RADIUS_EQUAL 4\nPHYSICS c_lj = 1e308\nANIMATE 20", r"c_lj = 1e\+308"),
    ("MAKE_SPHERE s=1 RADIUS_EQUAL 4\nPHYSICS c_p = 1e308", r"c_p = 1e\+308"),
    ("MAKE_SPHERE s=1 RADIUS_EQUAL 4\nPHYSICS lj_depth = 1e308", r"lj_depth = 1e\+308"),
    ("MAKE_SPHERE s=1 RADIUS_EQUAL 4\nPHYSICS dt = 1", r"allowed \(0, 0.1\]"),
    ('FOCUS 3\nSAVE "x.obj"', "0 particle"),                                   # trimesh error
    ('PARTICLE 0 0 0 s=1\nSAVE "x.obj"', "1 particle"),                         # found by fuzzing
    ('PARTICLE 0 0 0 s=1\nPARTICLE 1 0 0 s=1\nPARTICLE 2 0 0 s=1\nSAVE "x.obj"',
     "3 particles make no triangle"),                    # the long fuzz run: trimesh ValueError
    ('MESH "zero.ply"', "character device"),                                    # 5 GB
    ("DEFAULT s=1\nPARTICLE 0 0 0 s=1e-5", "ratio of 1e\\+05"),
    ("DEFAULT s=1\nCORRESPOND SEED 1 2 SWEEP 0 0 0 1 0 0", "sweep vector must not be 0 0 0"),
])
def test_issue_21_reproducers_are_clear_errors(text, match, tmp_path):
    import os

    _far_ply(tmp_path / "far.ply", 1e20)
    _far_ply(tmp_path / "tiny.ply", 0.0, 1e-38)
    os.symlink("/dev/zero", tmp_path / "zero.ply")
    s = Session(stdout=io.StringIO())
    s.base_dir = tmp_path
    with pytest.raises(ScriptError, match=match):
        s.run_string(text)
    assert not (tmp_path / "x.obj").exists()
    for system in s.systems.values():  # nothing non-finite was left to save
        assert np.isfinite(system.positions).all()


@pytest.mark.timeout(300)
def test_sizes_at_the_ratio_limit_animate_in_bounded_time():
    # issue 21: DEFAULT s=1, PARTICLE 0 0 0 s=1e-4, ANIMATE 1 ran for more than 60 s
    s = Session(stdout=io.StringIO())
    s.run_string("DEFAULT s=1\nPARTICLE 0 0 0 s=1e-4\nANIMATE 1\nPARTICLE NUMBER")
    assert s.particle_count() == 101 and np.isfinite(s.system.positions).all()


def test_make_and_rotate_with_extreme_numbers_warn_nothing():
    import warnings

    s = Session()
    s.run_string("DEFAULT s=1")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # 1e-320 divided by zero, 1e308 overflowed in a norm
        with pytest.raises(ScriptError, match=r"size 9.99989e-321 is out of range"):
            s.run_string("MAKE_SPHERE s=1e-320 RADIUS_EQUAL 4")
        with pytest.raises(ScriptError, match="torus major 1e\\+300 is beyond the coordinate"):
            s.run_string("MAKE_TORUS 1e300 1 SIZE = 1")
        before = s.system.positions.copy()
        s.run_string("ROTATE AXIS 1e308 1e308 0 ANGLE 90")
        s.run_string("ROTATE AXIS 1 1 0 ANGLE -90")
    assert np.allclose(s.system.positions, before, atol=1e-9)


def test_save_into_a_missing_folder_is_one_clear_line_and_writes_nothing(tmp_path):
    # issue 21 (outside the UI): no traceback, no partial or temporary file
    import subprocess
    import sys

    (tmp_path / "a.surf").write_text('DEFAULT s=1\nSAVE "nodir/x.ply"\nPARTICLE NUMBER\n')
    r = subprocess.run([sys.executable, "-c", "from surfels.cli import app; app()", "run", "a.surf",
                        "--quiet"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    from surfels._cache import MESSAGE

    err = [ln for ln in r.stderr.splitlines() if ln.strip() and ln != MESSAGE]
    assert r.returncode == 1 and len(err) == 1 and "Traceback" not in r.stderr, r.stderr
    assert err[0] == (f"error: a.surf:2:1: SAVE: cannot write {tmp_path}/nodir/x.ply: "
                      f"folder {tmp_path}/nodir does not exist")
    assert r.stdout.strip() == ""                       # the script stopped at SAVE
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.surf"]
    s = Session()
    s.base_dir = tmp_path
    s.run_string("DEFAULT s=1")
    before = s.snapshot()
    for name in ("nodir/x.ply", "nodir/x.obj", "a.surf/x.ply"):
        with pytest.raises(ScriptError, match="does not exist"):
            s.run_string(f'SAVE "{name}"')
        assert s.snapshot() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.surf"]


@settings(max_examples=3000, deadline=None)
@given(st.text(alphabet=' .+-eE0123456789aZ_=sx\t"#$', max_size=16))
def test_the_space_cut_tokenizer_finds_what_the_token_regex_finds(line):
    from surfels.script.parser import _regex_tokens, _tokens

    assert _tokens(line) == _regex_tokens(line)


def test_commands_built_without_init_carry_every_field():
    # the builder and the repeated-line copy set Command's fields one by one (parser._command,
    # cheaper than its frozen keyword __init__): a field added to Command must be set there too
    import dataclasses

    from surfels.script.parser import Command

    names = {f.name for f in dataclasses.fields(Command)}
    for cmd in parse('PARTICLE 1 2 3 s=1\nSAVE "a.ply"\nPARTICLE 1 2 3 s=1\nFOCUS 2'):
        assert set(vars(cmd)) == names
        assert cmd == Command(**vars(cmd))


def test_undo_puts_colors_and_attributes_back(monkeypatch):
    # the light records and the snapshot carry the looks (issue 23) of the systems
    s = Session(stdout=io.StringIO())
    s.run_string("DEFAULT s=1")
    s.system.set_colors((1.0, 0.0, 0.0))
    s.system.set_attribute("t", np.arange(100.0))
    before = s.snapshot()
    real = Session.add_particle

    def append_then_interrupt(self, *args):
        real(self, *args)
        raise KeyboardInterrupt

    monkeypatch.setattr(Session, "add_particle", append_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        s.run_string("PARTICLE 1 1 0 0 0 1 s=1")  # the focused record
    assert s.system.colors.shape == (100, 3) and s.system.attributes["t"].shape == (100,)
    assert s.snapshot() == before
    s.system.colors[:] = 0.25  # a snapshot compares them by value
    assert s.snapshot() != before


def test_a_script_is_parsed_with_the_collector_paused_and_left_as_it_was(monkeypatch, tmp_path):
    # a parse makes ~1 container a line that lives until the run ends: full collections
    # rescanning them made the cost per line grow with the script (benchmarks/bench_script.py)
    import gc

    from surfels import session as session_module

    seen = []
    real_parse, real_run = session_module.parse, Session._run

    def state(what):
        seen.append((what, gc.isenabled(), gc.get_freeze_count() > 0))

    monkeypatch.setattr(session_module, "parse", lambda *a: state("parse") or real_parse(*a))
    monkeypatch.setattr(Session, "_run", lambda self, c: state("run") or real_run(self, c))
    assert gc.isenabled() and gc.get_freeze_count() == 0
    big = "\n".join(f"PARTICLE {i} 0 0 0 0 1 s=1" for i in range(session_module.BIG_SCRIPT))
    s = Session(stdout=io.StringIO())
    s.run_string(big)
    assert seen == [("parse", False, False), ("run", True, True)]  # a big script: frozen
    assert s.particle_count() == session_module.BIG_SCRIPT
    assert gc.isenabled() and gc.get_freeze_count() == 0
    seen.clear()
    s.run_string("PARTICLE NUMBER")
    assert seen == [("parse", False, False), ("run", True, False)]  # a small one: not frozen
    for bad in ("PARTICLE NUMBER\nFOCUS 0", big + "\nPARTICLE 0 0 0 s=1e-9"):  # parse / run fails
        with pytest.raises(ScriptError):
            s.run_string(bad)
        assert gc.isenabled() and gc.get_freeze_count() == 0
    (tmp_path / "big.surf").write_text(big + '\nSCRIPT "small.surf"\n')
    (tmp_path / "small.surf").write_text("PARTICLE NUMBER\n")
    seen.clear()
    s.run_script(tmp_path / "big.surf")  # the nested script neither freezes nor unfreezes
    assert seen == [("run", True, True), ("run", True, True)]
    assert gc.isenabled() and gc.get_freeze_count() == 0
    gc.freeze()  # an application's own freeze is left alone
    try:
        s.run_string(big)
        assert gc.get_freeze_count() > 0  # (a frozen object that dies leaves the count)
    finally:
        gc.unfreeze()
    gc.disable()  # and so is a collector the application turned off
    try:
        s.run_string("PARTICLE NUMBER")
        assert not gc.isenabled()
    finally:
        gc.enable()
