"""The session's state as data (README "Architecture"): ``Settings``, what the setting
commands set, frozen; ``SceneState``, the settings and what the commands build besides
the systems (the focus, the STOP/GO and QUIT flags, the morph in progress, seeds, frames,
meshes); ``MorphRun``, the morph in progress.

A transaction's record of the scene is a copy of the ``SceneState`` (``copy_state``), or
the tuple of its values (``state_values``): its fields are the snapshot, so a field added
here is rolled back with no list to update. ``Session`` reads and writes the fields as its own attributes
(``session.focus``, ``session.grow``, ...): ``delegate`` makes those properties from the
fields.
"""

from __future__ import annotations

import operator
import warnings
from dataclasses import dataclass, field, fields
from typing import Any

from ..params import Params
from .scene import DEFAULT_MORPH_EPSILON, MacroSubmode, MorphMode

_MORPH_RUN_FIELDS = ("morph", "source", "destination", "source_version")


@dataclass(frozen=True)
class MorphRun:
    """The morph in progress (MORPH, COMPUTE CORRESPONDENCE; dropped by CORRESPOND SEED).

    Attributes:
        morph: the ``surfels.morph.Morph``.
        source: the number of its source system (the focused one when it was built).
        destination: the number of its destination system.
        source_version: the source system's ``version`` when the morph last put a frame
            into it: a later edit of the source (a new version) starts a new morph.
    """

    morph: Any
    source: int
    destination: int
    source_version: int

    def __iter__(self):
        """Deprecated: the 4-tuple ``(morph, source, destination, source_version)`` of
        surfels <= 0.9; use the attributes."""
        warnings.warn("Session.morph_run is a MorphRun: unpacking it as a 4-tuple is "
                      "deprecated; use .morph, .source, .destination, .source_version",
                      DeprecationWarning, stacklevel=2)
        return iter(tuple(getattr(self, f) for f in _MORPH_RUN_FIELDS))

    def __getitem__(self, k):
        """Deprecated: ``run[0]`` etc. of the old 4-tuple; use the attributes."""
        warnings.warn("Session.morph_run is a MorphRun: indexing it like a 4-tuple is "
                      "deprecated; use .morph, .source, .destination, .source_version",
                      DeprecationWarning, stacklevel=2)
        return tuple(getattr(self, f) for f in _MORPH_RUN_FIELDS)[k]


@dataclass(frozen=True)
class Settings:
    """What the setting commands set (CORRESPOND MOPS_* / PARAMETERS / TARGET / EPS,
    INTERPOLATION, DYNAMICS, PHYSICS). Frozen: a change makes a new ``Settings``, so a
    record of the settings is the object itself.

    Attributes:
        morph_mode: MorphMode (CORRESPOND MOPS_*).
        macro_submode: MacroSubmode (CORRESPOND PARAMETERS MOPS_MACRO).
        morph_target: destination system of MORPH, or None (the other system).
        morph_epsilon: eps of the morph, thesis §4.2.4 (CORRESPOND EPS).
        grow, stretch: interpolation heuristics on/off (INTERPOLATION).
        dynamics: physics on/off (DYNAMICS).
        params: the physics constants of every system (PHYSICS).
        max_particles: largest system a MAKE_* command may create (guards typos).
    """

    morph_mode: MorphMode = MorphMode.OFF
    macro_submode: MacroSubmode = MacroSubmode.EIGEN
    morph_target: int | None = None
    morph_epsilon: float = DEFAULT_MORPH_EPSILON
    grow: bool = False
    stretch: bool = False
    dynamics: bool = True
    params: Params = field(default_factory=Params)
    max_particles: int = 5_000_000


@dataclass(slots=True)
class SceneState:
    """The session's state besides its systems, simulations, camera and history: the
    fields are what a transaction records and puts back.

    Attributes:
        settings: the ``Settings``.
        focus: number of the focused system.
        paused: the STOP/GO flag a running morph reads.
        quit_requested: set by QUIT; a running script stops after that command.
        morph_run: the ``MorphRun`` in progress, or None.
        morph_seeds: seed pairs (``surfels.morph.correspond.Seed``) of CORRESPOND SEED.
        morph_frames: the ParticleSystems VISUALIZE loaded.
        meshes: {system number: Mesh} of TRIANGULATE.
    """

    settings: Settings = field(default_factory=Settings)
    focus: int = 1
    paused: bool = False
    quit_requested: bool = False
    morph_run: MorphRun | None = None
    morph_seeds: list = field(default_factory=list)
    morph_frames: list = field(default_factory=list)
    meshes: dict = field(default_factory=dict)


STATE_FIELDS = tuple(f.name for f in fields(SceneState))
SETTING_FIELDS = tuple(f.name for f in fields(Settings))
state_values = operator.attrgetter(*STATE_FIELDS)
"""``state_values(state)``: the tuple of a SceneState's values, in field order (one C
call: the record of a command that changes no container)."""
_CONTAINERS = (list, dict, set)


def copy_state(state: SceneState) -> SceneState:
    """A copy of ``state``: the same values, its lists and dicts copied (shallow: their
    items, seeds, frames and meshes, are never edited in place)."""
    return SceneState(*[v.copy() if type(v) in _CONTAINERS else v
                        for v in state_values(state)])


def delegate(cls: type) -> type:
    """Give ``cls`` (``Session``, whose ``_state`` is a ``SceneState``) a property per
    field of ``SceneState`` and of ``Settings`` but those it defines itself (``params``):
    ``session.focus`` is ``session._state.focus``, ``session.grow = True`` replaces the
    frozen settings with one whose ``grow`` is True."""
    for name in STATE_FIELDS:
        if name != "settings" and name not in vars(cls):
            setattr(cls, name, property(operator.attrgetter(f"_state.{name}"),
                                        _state_setter(name), doc=f"``SceneState.{name}``"))
    for name in SETTING_FIELDS:
        if name not in vars(cls):
            setattr(cls, name, property(operator.attrgetter(f"_state.settings.{name}"),
                                        _setting_setter(name), doc=f"``Settings.{name}``"))
    return cls


def _state_setter(name: str):
    if name == "morph_run":
        def set_run(self, value) -> None:
            if isinstance(value, tuple):
                warnings.warn("Session.morph_run takes a MorphRun; a 4-tuple is deprecated",
                              DeprecationWarning, stacklevel=2)
                value = MorphRun(*value)
            self._state.morph_run = value
        return set_run

    def set_field(self, value) -> None:
        setattr(self._state, name, value)
    return set_field


def with_setting(settings: Settings, name: str, value) -> Settings:
    """``dataclasses.replace(settings, name=value)`` in a tenth of its time (it runs
    ``__init__`` with every field: 7 us a change, the bulk of a setting command's cost;
    ``Settings`` has no ``__post_init__`` to skip)."""
    if name not in _SETTING_SET:
        raise TypeError(f"Settings has no field {name!r}")
    new = object.__new__(Settings)
    d = new.__dict__
    d.update(settings.__dict__)
    d[name] = value
    return new


_SETTING_SET = frozenset(SETTING_FIELDS)


def _setting_setter(name: str):
    def set_setting(self, value, _new=object.__new__, _cls=Settings) -> None:
        state = self._state
        old = state.settings.__dict__
        if old[name] is not value:  # with_setting, inlined (a setting command's cost)
            new = _new(_cls)
            d = new.__dict__
            d.update(old)
            d[name] = value
            state.settings = new
    return set_setting
