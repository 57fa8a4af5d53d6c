"""CORRESPOND EPS (the morph's eps, thesis §4.2.4) and the morph / mesh state a failing
command puts back (Session.morph_seeds, morph_run, morph_frames, meshes)."""

from __future__ import annotations

import math

import pytest

from surfels.errors import ScriptError, ValidationError
from surfels.script.commands import register_command, unregister_command
from surfels.script.parser import Command
from surfels.session import MorphRun, Session

TWO_SPHERES = ("MAKE_SPHERE s=1 RADIUS_EQUAL 3\nFOCUS 2\nMAKE_SPHERE 0.5 0 0 s=1 RADIUS_EQUAL 3.6\n"
               "FOCUS 1\nCORRESPOND MOPS_MICRO\n")


def test_default_is_the_thesis_value_and_reaches_the_morph():
    s = Session()
    assert s.morph_epsilon == 0.03
    s.run_string(TWO_SPHERES + "COMPUTE CORRESPONDENCE")
    assert s.morph_run.morph.params.epsilon == 0.03
    s.run_string("CORRESPOND EPS 0.07\nCOMPUTE CORRESPONDENCE")
    m = s.morph_run.morph
    assert s.morph_epsilon == 0.07 and m.params.epsilon == 0.07 and m.eps == 0.07
    assert s.history[-2] == "CORRESPOND EPS 0.07"


def test_eps_sets_how_far_the_morph_moves_the_particles():
    def morph(eps: float):
        s = Session()
        s.run_string(TWO_SPHERES + f"CORRESPOND EPS {eps}\nMORPH 3")
        r = s.morph_run.morph.record
        assert r.eps == [eps] * 3
        return r.max_move[-1], r.residual_mean[0] - r.residual_mean[-1]

    (move_small, closed_small), (move_large, closed_large) = morph(0.02), morph(0.2)
    assert 0 < move_small < move_large and 0 < closed_small < closed_large


def test_a_morph_in_progress_takes_the_new_eps():
    s = Session()
    s.run_string(TWO_SPHERES + "MORPH 2")
    m = s.morph_run.morph
    assert m.record.eps[-1] == 0.03
    s.run_string("CORRESPOND EPS 0.5\nMORPH 1")           # above the schedule's eps_max 0.3
    assert s.morph_run.morph is m and m.record.eps[-1] == 0.5 and m.params.eps_max >= 0.5


@pytest.mark.parametrize("bad, why", [("0", "(0, 1]"), ("-0.1", "(0, 1]"), ("1.5", "(0, 1]"),
                                      ("1e999", "out of range"), ("x", "expected a number")])
def test_bad_eps_is_a_located_error_and_changes_nothing(bad, why):
    s = Session()
    s.run_string("CORRESPOND EPS 0.05")
    before = s.snapshot()
    with pytest.raises(ScriptError) as info:
        s.run_string(f"CORRESPOND EPS 0.1\nCORRESPOND EPS {bad}", file="e.surf")
    assert (info.value.file, info.value.line, info.value.column) == ("e.surf", 2, 16)
    assert why in str(info.value)
    assert s.snapshot() == before and s.morph_epsilon == 0.05


@pytest.mark.parametrize("bad", [0.0, 2.0, math.nan, math.inf, True, "abc", None])
def test_api_and_unparsed_commands_are_validated_too(bad):
    s = Session()
    with pytest.raises(ValidationError, match=r"eps"):
        s.set_morph_epsilon(bad)
    before = s.snapshot()
    cmd = Command(name="CORRESPOND EPS", args={"epsilon": bad}, text="CORRESPOND EPS ?",
                  file="ui", line=3, column=1)
    with pytest.raises(ScriptError) as info:
        s.execute(cmd)
    assert (info.value.file, info.value.line) == ("ui", 3)
    assert s.snapshot() == before and s.morph_epsilon == 0.03


def test_failing_command_puts_morph_and_mesh_state_back():
    from surfels.morph.correspond import Seed

    s = Session()
    s.morph_seeds.append(Seed(0, 1))
    s.meshes[1] = object()
    kept = (list(s.morph_seeds), dict(s.meshes))
    before = s.snapshot()

    def breaks(session, command):
        session.morph_seeds.append(Seed(2, 3))             # in place ...
        session.meshes[2] = object()
        session.morph_frames = [object()]                   # ... and replaced
        session.morph_run = MorphRun("a morph", 1, 2, 0)
        session.morph_epsilon = 0.5
        raise command.error("broken on purpose")

    register_command("BREAK_STATE", breaks)
    try:
        with pytest.raises(ScriptError, match="broken on purpose"):
            s.run_string("BREAK_STATE")
    finally:
        unregister_command("BREAK_STATE")
    assert (s.morph_seeds, s.meshes) == kept
    assert s.morph_frames == [] and s.morph_run is None and s.morph_epsilon == 0.03
    assert s.snapshot() == before
