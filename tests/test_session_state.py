"""The session's state as data: a failing command puts back every field of ``SceneState``
and ``Settings`` (the fields are the record, no list of names), the settings are frozen,
``morph_run`` is a ``MorphRun`` (its old 4-tuple form deprecated)."""

from __future__ import annotations

import copy
import dataclasses
import io

import pytest

import surfels
from surfels.errors import ScriptError, ValidationError
from surfels.script.commands import register_command, unregister_command
from surfels.session import MacroSubmode, MorphMode, MorphRun, SceneState, Session, Settings
from surfels.session.state import SETTING_FIELDS, STATE_FIELDS

NOT_ROLLED_BACK = {"ui", "stdout", "progress_factory", "base_dir", "report_every",
                   "_script_stack", "_depth"}
"""Session attributes outside a transaction's record: the surroundings of a session (its
output, its UI, its folder) and the running script's stack."""
RECORDED_APART = {"_state", "systems", "simulations", "camera", "history"}
"""Session attributes a transaction records with logic of their own (arrays, counters)."""

OTHER_VALUE = {
    "focus": 3, "paused": True, "quit_requested": True,
    "morph_run": MorphRun("a morph", 1, 2, 0), "morph_seeds": ["a seed"],
    "morph_frames": ["a frame"], "meshes": {1: "a mesh"},
    "morph_mode": MorphMode.BOTH, "macro_submode": MacroSubmode.RIGID, "morph_target": 2,
    "morph_epsilon": 0.5, "grow": True, "stretch": True, "dynamics": False,
    "params": surfels.Params(damping=2.0), "max_particles": 7,
}


def test_every_session_attribute_is_state_or_said_not_to_be():
    """A new attribute of Session belongs in SceneState or Settings (then it is rolled
    back with nothing else to edit) or in one of the two sets above."""
    attrs = set(vars(Session()))
    assert attrs == NOT_ROLLED_BACK | RECORDED_APART, attrs ^ (NOT_ROLLED_BACK | RECORDED_APART)
    assert set(OTHER_VALUE) == (set(STATE_FIELDS) | set(SETTING_FIELDS)) - {"settings"}


CONTAINERS = ("morph_seeds", "morph_frames", "meshes")


@pytest.mark.parametrize("name,word", [(n, "BREAK_FIELD") for n in sorted(OTHER_VALUE)] +
                         [(n, "FOCUS") for n in sorted(OTHER_VALUE) if n not in CONTAINERS])
def test_a_failing_command_puts_back_every_field(name, word, monkeypatch):
    """BREAK_FIELD: a plug-in command (the owned snapshot); FOCUS: a built-in "scalars"
    command (the light record; such a command touches no container)."""
    from surfels.script import commands as cmds

    s = Session(stdout=io.StringIO())
    before = s.snapshot()
    old = copy.copy(getattr(s, name))
    value = OTHER_VALUE[name]

    def breaks(session, command):
        if name == "meshes":
            session.meshes.update(value)                    # in place
        elif name in CONTAINERS:
            getattr(session, name).extend(value)            # in place
        else:
            setattr(session, name, value)
        assert getattr(session, name) == value
        raise command.error("broken on purpose")

    if word == "FOCUS":  # the built-in handler object: UNDO_SCOPE's "scalars" record
        monkeypatch.setitem(cmds.COMMANDS, word, breaks)
        monkeypatch.setitem(cmds.BUILTIN_COMMANDS, word, breaks)
        text = "FOCUS 2"
    else:
        register_command(word, breaks)
        text = word
    try:
        with pytest.raises(ScriptError, match="broken on purpose"):
            s.run_string(text)
    finally:
        if word != "FOCUS":
            unregister_command(word)
    assert getattr(s, name) == old and s.snapshot() == before


def test_restoring_a_snapshot_twice_gives_the_same_state():
    s = Session(stdout=io.StringIO())
    state = s.state
    snap = s.snapshot()
    s.morph_seeds.append("x")
    s.restore(snap)
    assert s.state is state            # put back into the same object (a UI may hold it)
    s.morph_seeds.append("y")            # edits the live list, not the snapshot's
    s.restore(snap)
    assert s.morph_seeds == [] and s.snapshot() == snap


def test_settings_are_frozen_and_replaced_whole():
    s = Session()
    first = s.settings
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.settings.grow = True
    s.grow = True
    assert s.settings is not first and s.settings.grow and not first.grow
    assert s.state.settings is s.settings and isinstance(s.state, SceneState)
    s.settings = dataclasses.replace(s.settings, params=surfels.Params(damping=3.0))
    assert s.simulation().params.damping == 3.0      # the simulations take new params
    with pytest.raises(ValidationError, match="must be a Settings"):
        s.settings = {"grow": False}
    with pytest.raises(ValidationError, match="must be a Params"):
        Session(params={"damping": 1.0})
    assert Settings() == Session().settings


def test_morph_run_is_a_dataclass_and_its_tuple_form_is_deprecated():
    run = MorphRun("m", 1, 2, 5)
    assert (run.morph, run.source, run.destination, run.source_version) == ("m", 1, 2, 5)
    with pytest.warns(DeprecationWarning, match="MorphRun"):
        assert run[1] == 1
    with pytest.warns(DeprecationWarning, match="MorphRun"):
        m, src, dst, version = run
    assert (m, src, dst, version) == ("m", 1, 2, 5)
    s = Session()
    with pytest.warns(DeprecationWarning, match="4-tuple"):
        s.morph_run = ("m", 1, 2, 5)
    assert s.morph_run == run


@pytest.mark.parametrize("name", SETTING_FIELDS)
def test_a_setting_changes_that_field_alone(name):
    """``session.X = v`` makes the Settings ``dataclasses.replace`` would (fast path)."""
    s = Session()
    first = s.settings
    setattr(s, name, OTHER_VALUE[name])
    assert s.settings == dataclasses.replace(first, **{name: OTHER_VALUE[name]})
    assert first == Settings() and hash(s.settings) == hash(
        dataclasses.replace(first, **{name: OTHER_VALUE[name]}))
