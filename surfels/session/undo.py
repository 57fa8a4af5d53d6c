"""The session's transactions (README "Architecture"): what a command can change
(``UNDO_SCOPE``), the record ``Session.execute`` keeps of it, and ``SessionSnapshot`` /
``restore`` for every other command. ``Transactions`` is the part of ``Session`` that
takes and puts back these records."""

from __future__ import annotations

import copy
import operator
import warnings
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..physics.simulation import Simulation
from ..render.camera import Camera
from ..system import ParticleSystem
from .state import SETTING_FIELDS, STATE_FIELDS, SceneState, copy_state, state_values


_SYS_ARRAYS = ParticleSystem._ARRAYS
_get_arrays = operator.attrgetter(*_SYS_ARRAYS)
_SETTINGS_AT = STATE_FIELDS.index("settings")


# What the built-in handler of a command can change, so that its transaction records only
# that and costs O(what the command changes):
# - "nothing": it only reads (no record);
# - "scalars": the settings, the flags and the focus (FOCUS may add an empty system): the
#   record is the values of the SceneState's fields (its containers shared: these
#   commands do not touch them), the system numbers and the simulations' flags;
# - "focused": it changes only the focused system (created if need be), appending to its
#   arrays or replacing them whole, never writing into one: the record is that system's
#   array references;
# - "refs": like "focused" for any system, and the simulations: references to every
#   system's arrays (a snapshot that is not ``owned``).
# Every other command, and a built-in word whose handler register_command replaced, gets
# the owned snapshot (copies), at most what the command itself costs (ANIMATE, the
# tools, SCRIPT, MORPH, VOLUME ...).
UNDO_SCOPE: dict[str, str] = {
    "PARTICLE NUMBER": "nothing",
    **dict.fromkeys(("CORRESPOND", "CORRESPOND PARAMETERS", "CORRESPOND TARGET", "CORRESPOND EPS",
                     "DYNAMICS", "FOCUS", "INTERPOLATION", "STOP", "GO", "QUIT", "PHYSICS"),
                    "scalars"),
    **dict.fromkeys(("DEFAULT", "HIGHLIGHT", "HIGHLIGHT ALL", "HIGHLIGHT NONE", "LOAD",
                     "MAKE_SPHERE", "MAKE_TORUS", "PARTICLE", "ROTATE"), "focused"),
    **dict.fromkeys(("CAMERA RESET", "PARTICLE DELETE", "SAVE"), "refs"),
}
COPY_FREE = frozenset(UNDO_SCOPE)
"""Commands whose transaction copies no array (see ``UNDO_SCOPE``)."""


@dataclass
class SessionSnapshot:
    """Everything ``Session.restore`` needs to put a session back; compares by value.

    ``state`` is a copy of the session's ``SceneState`` (settings, focus, flags, the morph
    in progress, seeds, frames, meshes: its fields are the record, no list of names).
    ``owned``: the arrays are copies (``Session.snapshot``); otherwise they are the
    session's own arrays, which the command being undone did not write into, and
    ``history`` is None: the history is cut back to ``history_len`` lines. ``camera`` is
    None for a command that cannot move it.
    """

    systems: dict[int, tuple[ParticleSystem, dict[str, np.ndarray], float]]
    sims: dict[int, tuple[Simulation, int, list, bool]]
    state: SceneState
    camera: Camera | None
    history: list[str] | None
    history_len: int = 0
    owned: bool = True

    @property
    def scalars(self) -> dict[str, Any]:
        """Deprecated: ``{name: value}`` of the settings and the state (surfels <= 0.9);
        use ``state``."""
        warnings.warn("SessionSnapshot.scalars is deprecated: use SessionSnapshot.state "
                      "(a SceneState)", DeprecationWarning, stacklevel=2)
        return {**{n: getattr(self.state.settings, n) for n in SETTING_FIELDS},
                **{n: getattr(self.state, n) for n in STATE_FIELDS if n != "settings"}}

    def __eq__(self, other) -> bool:
        if not isinstance(other, SessionSnapshot):
            return NotImplemented
        if self.systems.keys() != other.systems.keys():
            return False
        for k, (_, arrays, scale) in self.systems.items():
            _, o_arrays, o_scale = other.systems[k]
            if scale != o_scale or any(
                    arrays[a].shape != o_arrays[a].shape or not np.array_equal(arrays[a], o_arrays[a])
                    for a in _SYS_ARRAYS) or not _same_looks(arrays["looks"], o_arrays["looks"]):
                return False
        # hooks are compared by kind: their own state is not comparable by value
        sims = {k: (v[1], [type(h).__name__ for h in v[2]], v[3]) for k, v in self.sims.items()}
        o_sims = {k: (v[1], [type(h).__name__ for h in v[2]], v[3]) for k, v in other.sims.items()}
        return (sims == o_sims and self.state == other.state
                and (self.camera is None) == (other.camera is None)
                and (self.camera is None or _camera_state(self.camera) == _camera_state(other.camera))
                and self.history == other.history)


def _camera_state(cam: Camera) -> tuple:
    return tuple((f.name, tuple(np.ravel(v)) if isinstance(v := getattr(cam, f.name), np.ndarray)
                  else v) for f in fields(cam) if f.compare)


def _copy_looks(state: dict) -> dict:
    """A copy of ``ParticleSystem.looks_state()`` (the arrays copied)."""
    return {"colors": None if state["colors"] is None else state["colors"].copy(),
            "attributes": {k: v.copy() for k, v in state["attributes"].items()}}


def _copy_columns(state: dict) -> dict:
    """A copy of ``ParticleSystem.columns_state()`` (the values copied, the fills kept)."""
    return {k: (v.copy(), fill) for k, (v, fill) in state.items()}


def _same_looks(a: dict, b: dict) -> bool:
    """Whether two ``looks_state()`` hold equal colors and attributes."""
    if (a["colors"] is None) != (b["colors"] is None) or a["attributes"].keys() != b["attributes"].keys():
        return False
    return ((a["colors"] is None or np.array_equal(a["colors"], b["colors"]))
            and all(np.array_equal(v, b["attributes"][k]) for k, v in a["attributes"].items()))


class Transactions:
    """``Session``'s snapshot / restore and the smaller records of ``UNDO_SCOPE``."""

    def snapshot(self) -> SessionSnapshot:
        """A deep copy of the state (systems, simulations' counters, flags, camera, history)."""
        return self._snapshot(owned=True)

    def _snapshot(self, owned: bool, camera: bool = True) -> SessionSnapshot:
        """The state; with ``owned`` False the arrays and history are not copied (the
        transaction of a ``COPY_FREE`` command), without ``camera`` not the camera."""
        return SessionSnapshot(
            systems={k: (s, {**{a: getattr(s, a).copy() if owned else getattr(s, a)
                                for a in _SYS_ARRAYS},
                             "looks": _copy_looks(s.looks_state()) if owned else s.looks_state(),
                             "columns": _copy_columns(s.columns_state()) if owned
                             else s.columns_state()},
                         s.scale)
                     for k, s in self.systems.items()},
            sims={k: (sim, sim.iteration, list(sim.hooks), sim.dynamics)
                  for k, sim in self.simulations.items()},
            state=copy_state(self._state),
            camera=self.camera.copy() if camera else None,
            history=list(self.history) if owned else None,
            history_len=len(self.history), owned=owned)

    def restore(self, snap: SessionSnapshot) -> None:
        """Put the session back to ``snap`` (the same system objects, with their old arrays)."""
        self.systems = {}
        for k, (obj, arrays, scale) in snap.systems.items():
            changed = obj.scale != scale or any(
                getattr(obj, a) is not arrays[a] and (
                    getattr(obj, a).shape != arrays[a].shape
                    or not np.array_equal(getattr(obj, a), arrays[a]))
                for a in _SYS_ARRAYS)
            for a in _SYS_ARRAYS:
                setattr(obj, a, arrays[a].copy() if snap.owned else arrays[a])
            obj.set_looks_state(_copy_looks(arrays["looks"]) if snap.owned else arrays["looks"])
            obj.set_columns_state(_copy_columns(arrays["columns"]) if snap.owned
                                  else arrays["columns"])
            obj.scale = scale
            if changed:  # an untouched system keeps its version (a running morph goes on)
                obj.version += 1
            self.systems[k] = obj
        self.simulations = {}
        for k, (sim, iteration, hooks, dyn) in snap.sims.items():
            sim.system = self.systems[k]
            sim.iteration = iteration
            sim.hooks[:] = hooks
            sim.dynamics = dyn
            sim.params = snap.state.settings.params  # also drops the neighbor list
            self.simulations[k] = sim
        state, saved = self._state, copy_state(snap.state)  # the snapshot stays as it is
        for name in STATE_FIELDS:  # into the same SceneState object (others may hold it)
            setattr(state, name, getattr(saved, name))
        if snap.camera is not None:
            self.camera.__dict__.update(copy.deepcopy(snap.camera.__dict__))
        if snap.history is not None:
            self.history = list(snap.history)
        else:
            del self.history[snap.history_len:]

    def _scalar_record(self) -> tuple:
        """What a "scalars" command (``UNDO_SCOPE``) can change: the state (settings,
        focus, flags), the system numbers and each simulation's dynamics flag."""
        return ("scalars", tuple(self.systems), state_values(self._state),
                [(sim, sim.dynamics) for sim in self.simulations.values()] if self.simulations else ())

    def _focused_record(self) -> tuple:
        """What a "focused" command (``UNDO_SCOPE``) can change: the focused system's arrays
        (references) and scale, and the system numbers."""
        s = self.systems.get(self.focus)
        return ("focused", tuple(self.systems), self.focus,
                None if s is None else (s, _get_arrays(s), s.scale, s.looks_state(),
                                        s.columns_state()))

    def _undo(self, undo) -> None:
        """Put back what a failed command changed (its record from ``execute``)."""
        if undo is None:
            return
        if isinstance(undo, SessionSnapshot):
            self.restore(undo)
            return
        kind, keys = undo[0], undo[1]
        for k in [k for k in self.systems if k not in keys]:  # a system the command made
            del self.systems[k]
            self.simulations.pop(k, None)
        if kind == "scalars":
            state = self._state
            settings = undo[2][_SETTINGS_AT]
            if settings.params is not state.settings.params:
                self.params = settings.params   # every simulation's too (drops its list)
            for name, value in zip(STATE_FIELDS, undo[2]):
                setattr(state, name, value)
            for sim, dynamics in undo[3]:
                sim.dynamics = dynamics
            return
        k, saved = undo[2], undo[3]
        if saved is None:
            return
        obj, arrays, scale, looks, columns = saved
        obj.set_looks_state(looks)
        obj.set_columns_state(columns)
        if obj.scale != scale or any(getattr(obj, a) is not v for a, v in zip(_SYS_ARRAYS, arrays)):
            for a, v in zip(_SYS_ARRAYS, arrays):
                setattr(obj, a, v)
            obj.scale = scale
            obj.version += 1
            sim = self.simulations.get(k)
            if sim is not None:
                sim.params = sim.params  # drops its neighbor list
