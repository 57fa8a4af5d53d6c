"""Session: the application state behind the script language, the CLI and the UI.

A Session holds numbered particle systems (from 1) and the focus, one Simulation per
system (systems never interact with each other; ``animate`` steps every one), the
morph mode and macro submode, the interpolation toggles, dynamics on/off, the camera,
the physics Params, the STOP/GO flag and a history of executed command lines.

Every script command is one Session method call (surfels/script/commands.py maps
them). ``execute`` runs a parsed command as a transaction: when it fails the session
is restored exactly as it was before, from a record of what the command can change
(``UNDO_SCOPE``: nothing, the flags, the focused system's array references) or else a
``snapshot`` (``restore``); files it already wrote stay written (every write is atomic,
so they are complete).

Semantics where the thesis is silent (DESIGN §5):
- Commands that make particles add them to the focused system (system 1 at start),
  creating it when it does not exist yet; ``FOCUS k`` creates system k empty.
- ``ROTATE AXIS`` turns the focused system about the axis through the origin (the
  ``CENTER x y z`` extension names another point on the axis).
- ``HIGHLIGHT x y z SIZE = r`` selects exactly the focused system's particles whose
  centers lie within r of the point (the previous selection is replaced).
- ``PARTICLE x y z s=`` without a normal takes the normal of the nearest particle of
  the focused system (+z in an empty system).
"""

from __future__ import annotations

import gc
import os
import sys
from pathlib import Path
from typing import Any, Callable, TextIO

import numpy as np

from ..errors import (FileFormatError, NotBuiltError, ScriptError, SurfelsError,
                      ValidationError)
from ..io.formats import BY_SUFFIX as FILE_FORMATS, suffix_of
from ..params import Params
from ..physics.simulation import Simulation
from ..render.camera import Camera
from ..script.commands import BUILTIN_COMMANDS, handler_for
from ..script.commands import register_command, unregister_command  # noqa: F401 (re-export)
from ..script.parser import Command, parse
from ..system import ParticleSystem
from .scene import MacroSubmode, MorphMode, SceneCommands
from .state import MorphRun, SceneState, Settings, delegate, with_setting
from .undo import COPY_FREE, UNDO_SCOPE, SessionSnapshot, Transactions  # noqa: F401 (re-export)

__all__ = ["LOADERS", "MacroSubmode", "MorphMode", "MorphRun", "SAVERS", "SceneState", "Session",
           "SessionSnapshot", "Settings", "reader_for", "register_command", "register_loader",
           "register_saver", "run_script", "writer_for"]


# --------------------------------------------------------- file formats
LOADERS: dict[str, Callable[[Path], ParticleSystem]] = {}
"""Readers by lower-case suffix: ``fn(path) -> ParticleSystem`` (LOAD)."""
SAVERS: dict[str, Callable[[ParticleSystem, Path], Any]] = {}
"""Writers by lower-case suffix: ``fn(system, path)``, atomic (SAVE)."""


def register_loader(suffix: str, fn: Callable[[Path], ParticleSystem]) -> None:
    """LOAD files ending in ``suffix`` (e.g. ``".obj"``) with ``fn(path) -> ParticleSystem``."""
    LOADERS[_suffix(suffix)] = fn


def register_saver(suffix: str, fn: Callable[[ParticleSystem, Path], Any]) -> None:
    """SAVE files ending in ``suffix`` with ``fn(system, path)`` (it must write atomically)."""
    SAVERS[_suffix(suffix)] = fn


def _suffix(s: str) -> str:
    s = str(s).lower()
    return s if s.startswith(".") else "." + s


def _ply_load(path: Path) -> ParticleSystem:
    from ..io import load

    return load(path)


def _ply_save(system: ParticleSystem, path: Path) -> None:
    from ..io import save

    save(system, path)


register_loader(".ply", _ply_load)
register_saver(".ply", _ply_save)


def reader_for(path) -> Callable[[Path], ParticleSystem]:
    """The LOADERS entry for ``path``'s suffix (NotBuiltError / ValidationError if none)."""
    return _format_for(LOADERS, Path(path), "LOAD")


def writer_for(path) -> Callable[[ParticleSystem, Path], Any]:
    """The SAVERS entry for ``path``'s suffix (NotBuiltError / ValidationError if none)."""
    return _format_for(SAVERS, Path(path), "SAVE")


def _format_for(table: dict, path: Path, verb: str):
    from ..script.commands import load_registrars

    load_registrars()
    suffix = suffix_of(path)
    if suffix in table:
        return table[suffix]
    fmt = FILE_FORMATS.get(suffix)  # a format surfels knows, with no reader / writer here
    if fmt is not None and verb == "LOAD" and "volume" in fmt.reads:
        raise ValidationError(f"{path.name}: {verb} reads particle files, meshes and point "
                              f"sets; a volume ({fmt.description}) is sampled with VOLUME "
                              f'"{path.name}" s=<size> 0 0 <iterations>')
    kinds = fmt.reads if fmt is not None and verb == "LOAD" else fmt.writes if fmt else ()
    if set(kinds) & {"particles", "mesh", "points"}:
        raise NotBuiltError(f"{verb}: {path.name}: {verb} of {fmt.description} files is not "
                            "built yet")
    if fmt is not None:
        raise ValidationError(f"{path.name}: {verb} does not {'read' if verb == 'LOAD' else 'write'} "
                              f"{fmt.description} files; it takes {', '.join(sorted(table))}")
    known = ", ".join(sorted(table)) or "none"
    raise ValidationError(f"{path.name}: unknown file type {suffix or '(no suffix)'!r}; "
                          f"known: {known}")


BIG_SCRIPT = 10_000
"""Commands from which a parsed script is kept out of the garbage collector's scans while
it runs (``Session._parse_then_run``)."""
MAX_SCRIPT_DEPTH = 64
"""Most scripts one SCRIPT chain may nest (a deeper chain is an error, not a crash)."""


class _NullProgress:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def update(self, done: int) -> None:
        """Report ``done`` of the total steps."""


ProgressFactory = Callable[[str, int], Any]


# --------------------------------------------------------------- Session
@delegate
class Session(SceneCommands, Transactions):
    """Numbered particle systems, focus, modes, camera and params (README "Script language").

    Args:
        params: physics constants for every system (default ``Params()``).
        stdout: where PARTICLE NUMBER and other output go (default ``sys.stdout``).
        progress: ``factory(description, total)`` returning a context manager with
            ``update(done)``; the CLI passes a rich progress bar. Default: silent.

    Every field of ``SceneState`` (``focus``, ``paused``, ``quit_requested``,
    ``morph_run``: a ``MorphRun`` or None, ``morph_seeds``, ``morph_frames``, ``meshes``)
    and of ``Settings`` (``morph_mode``, ``macro_submode``, ``morph_target``,
    ``morph_epsilon``, ``grow``, ``stretch``, ``dynamics``, ``params``,
    ``max_particles``) reads and writes as an attribute of the session; ``state`` and
    ``settings`` are the objects (what a transaction records).

    Attributes:
        systems: {number: ParticleSystem}, numbered from 1.
        simulations: {number: Simulation}, created on demand.
        ui: the running web UI (``surfels.ui.UIApp``) the UI command opened, or None;
            not part of snapshot/restore.
        camera: the surfels.render Camera (CAMERA RESET puts it back to its start).
        history: executed top-level command lines, replayable (file names absolute).
        base_dir: folder relative file names resolve against outside scripts.
        report_every: ANIMATE reports progress after every this many steps; the steps
            in between may run on the simulation's cell-sorted copy (default 8; the web
            UI, which redraws and takes clicks at each report, sets 1).
    """

    def __init__(self, params: Params | None = None, stdout: TextIO | None = None,
                 progress: ProgressFactory | None = None):
        self._state = SceneState(Settings())
        self.systems: dict[int, ParticleSystem] = {}
        self.simulations: dict[int, Simulation] = {}
        if params is not None:
            self.params = params   # the setter checks it
        self.ui: Any = None
        self.camera = Camera()
        self.history: list[str] = []
        self.base_dir = Path.cwd()
        self.stdout = stdout
        self.progress_factory = progress
        self.report_every = 8
        self._script_stack: list[Path] = []
        self._depth = 0

    # -------------------------------------------------------------- state
    @property
    def state(self) -> SceneState:
        """The settings, focus, flags and morph state (``SceneState``; its fields are what
        a transaction records)."""
        return self._state

    @property
    def settings(self) -> Settings:
        """What the setting commands set (frozen ``Settings``)."""
        return self._state.settings

    @settings.setter
    def settings(self, value: Settings) -> None:
        if not isinstance(value, Settings):
            raise ValidationError(f"settings must be a Settings, got {type(value).__name__}")
        if value.params is not self._state.settings.params:
            self.params = value.params
        self._state.settings = value

    @property
    def params(self) -> Params:
        """Physics constants of every system."""
        return self._state.settings.params

    @params.setter
    def params(self, value: Params) -> None:
        if not isinstance(value, Params):
            raise ValidationError(f"params must be a Params, got {type(value).__name__}")
        self._state.settings = with_setting(self._state.settings, "params", value)
        for sim in self.simulations.values():
            sim.params = value

    @property
    def system(self) -> ParticleSystem:
        """The focused system (created empty if it does not exist yet)."""
        return self._ensure(self.focus)

    def _ensure(self, k: int) -> ParticleSystem:
        if k not in self.systems:
            self.systems[k] = ParticleSystem.empty()
        return self.systems[k]

    def simulation(self, k: int | None = None) -> Simulation:
        """The Simulation of system k (the focused one by default), created on demand."""
        k = self.focus if k is None else k
        sys_k = self._ensure(k)
        sim = self.simulations.get(k)
        if sim is None or sim.system is not sys_k:
            sim = Simulation(sys_k, self.params)
            sim.dynamics = self.dynamics
            self.simulations[k] = sim
        return sim

    def echo(self, text: str) -> None:
        """Print a line of command output (PARTICLE NUMBER)."""
        print(text, file=self.stdout or sys.stdout, flush=True)

    def progress(self, description: str, total: int):
        """A progress reporter (context manager with ``update(done)``) for long commands."""
        if self.progress_factory is None or total <= 0:
            return _NullProgress()
        return self.progress_factory(description, total)

    def load(self, path) -> np.ndarray:
        """LOAD: add the particles of a file (PLY, or a registered suffix) to the focused system."""
        from ..io.paths import regular_file

        path = self._resolve(path)
        if os.path.lexists(path):  # a folder or a device is named as such, before its suffix
            regular_file(path)
        fn = reader_for(path)
        regular_file(path)
        return self.add_particles(fn(path))

    def save(self, path) -> Path:
        """SAVE: write the focused system atomically (PLY, or a registered suffix)."""
        path = self._resolve(path)
        fn = writer_for(path)
        if self.focus not in self.systems:
            raise ValidationError(f"system {self.focus} does not exist yet: nothing to save "
                                  "(make particles first, e.g. DEFAULT s=1)")
        n = self.systems[self.focus].n
        if n < 3 and path.suffix.lower() != ".ply":  # the other formats are meshes
            raise ValidationError(f"system {self.focus} has {n} particle(s): a mesh needs at "
                                  f"least 3 ({path.name} was not written)")
        fn(self.systems[self.focus], path)
        return path

    # ---------------------------------------------------------- execution
    def _resolve(self, path) -> Path:
        p = Path(path).expanduser()
        return p if p.is_absolute() else self.base_dir / p

    def execute(self, command) -> None:
        """Run one command (a parsed ``Command`` or script text) as a transaction.

        Raises:
            ScriptError: located FILE:LINE:COL; the session is as it was before. A
                missing capability raises ``ScriptNotBuiltError`` (both a ScriptError
                and a NotBuiltError).
        """
        if not isinstance(command, Command):
            for cmd in parse(str(command), "<command>", self.base_dir):
                self.execute(cmd)
                if self.quit_requested:
                    break
            return
        name = command.name
        try:
            handler = handler_for(name)
        except NotBuiltError as exc:
            raise ScriptNotBuiltError(str(exc), command.file, command.line, command.column) from exc
        scope = UNDO_SCOPE.get(name) if handler is BUILTIN_COMMANDS.get(name) else None
        if scope is None:
            undo = self._snapshot(owned=True)
        elif scope == "scalars":
            undo = self._scalar_record()
        elif scope == "focused":
            undo = self._focused_record()
        elif scope == "refs":
            undo = self._snapshot(owned=False, camera=name == "CAMERA RESET")
        else:
            undo = None
        self._depth += 1
        try:
            handler(self, command)
        except BaseException as exc:
            self._undo(undo)
            raise self._located(command, exc)
        finally:
            self._depth -= 1
        if self._depth == 0 and name != "QUIT":
            self.history.append(command.replayable_text())

    @staticmethod
    def _located(command, exc: BaseException) -> BaseException:
        """The error a failed command raises: ``exc`` located FILE:LINE:COL as a ScriptError
        (surfels errors, memory, OS errors), or ``exc`` itself with a note naming the line."""
        where = (command.file, command.line, command.column)
        if isinstance(exc, ScriptError):
            return exc
        if isinstance(exc, NotBuiltError):
            err = ScriptNotBuiltError(str(exc), *where)
        elif isinstance(exc, SurfelsError):
            err = command.error(f"{command.name}: {exc}")
        elif isinstance(exc, MemoryError):
            err = command.error(f"{command.name}: not enough memory for this command")
            err.__suppress_context__ = True
            return err
        elif isinstance(exc, OSError):
            what = f"{exc.strerror or exc}" + (f": {exc.filename}" if exc.filename else "")
            err = command.error(f"{command.name}: {what}")
        else:
            if isinstance(exc, Exception) and hasattr(exc, "add_note"):
                exc.add_note(f"surfels: while running {command.file}:{command.line}:"
                             f"{command.column}: {command.text}")
            return exc
        err.__cause__, err.__suppress_context__ = exc, True
        return err

    def run_string(self, text: str, file: str = "<string>") -> None:
        """Parse ``text`` entirely, then run its commands in order (stops at QUIT).

        Relative file names resolve against ``base_dir``.
        """
        if not self._script_stack and self._depth == 0:
            self.quit_requested = False
        self._parse_then_run(lambda: parse(text, file, self.base_dir))

    def run_script(self, path, display: str | None = None, origin=None) -> None:
        """Run a script file: parse it whole, then execute command by command.

        Relative file names in it resolve against its folder; scripts may include scripts
        (SCRIPT "f"); a script that includes itself (directly or not) is an error.

        Args:
            path: the script file (relative to ``base_dir``).
            display: name shown in errors (default ``path`` as given).
            origin: the SCRIPT Command that includes this script (errors about the
                file itself, a cycle or a missing file, are located there).

        Raises:
            ScriptError: FILE:LINE:COL of the first failing command; commands before it
                stay done, files they SAVEd are complete.
        """
        from ..script.parser import parse_file

        shown = display or str(path)
        real = self._resolve(path).resolve()
        if real in self._script_stack:
            chain = [p.name for p in self._script_stack[self._script_stack.index(real):]]
            msg = f"script cycle: {' -> '.join(chain + [real.name])}"
            raise origin.error(f"SCRIPT: {msg}") if origin is not None else ScriptError(msg, shown)
        if len(self._script_stack) >= MAX_SCRIPT_DEPTH:
            msg = (f"scripts nest deeper than {MAX_SCRIPT_DEPTH} (SCRIPT inside SCRIPT ...); "
                   f"{real.name} would be level {len(self._script_stack) + 1}")
            raise origin.error(f"SCRIPT: {msg}") if origin is not None else ScriptError(msg, shown)
        if origin is not None:
            from ..io.paths import regular_file

            try:
                regular_file(real, "script")
            except FileFormatError as exc:
                why = str(exc).split(": ", 1)[1]
                raise origin.error(f"SCRIPT: {shown}: "
                                   f"{'no such script file' if why == 'no such file' else why}") from None
        def parse_it():
            try:
                return parse_file(real, shown)
            except ScriptError as exc:
                if origin is None or exc.line is not None:
                    raise
                raise origin.error(f"SCRIPT: {exc}") from None

        if not self._script_stack and self._depth == 0:
            self.quit_requested = False
        self._script_stack.append(real)
        try:
            self._parse_then_run(parse_it)
        finally:
            self._script_stack.pop()

    def _parse_then_run(self, parse_it: Callable[[], list[Command]]) -> None:
        """Parse (``parse_it()``) with the cyclic garbage collector paused, then run.

        A parse makes about one container object a line (a Command's args) that lives
        until the run ends and takes part in no cycle. With the collector on, its full
        collections rescanned all of them while the list grew (200k lines: three, 0.3 s,
        a tenth of the parse; 20k lines: none), so the cost per line grew with the
        script. The collector is off while parsing; the commands of a script of
        ``BIG_SCRIPT`` or more are then set aside from it (``gc.freeze``: not scanned,
        not collected) until the run ends, unless objects are frozen already (a nested
        script, an application's own freeze). Cycles made meanwhile are collected as
        before, the frozen ones after the run.
        """
        paused = gc.isenabled()
        frozen = False
        if paused:
            gc.disable()
        try:
            commands = parse_it()
            if paused and len(commands) >= BIG_SCRIPT and gc.get_freeze_count() == 0:
                gc.freeze()
                frozen = True
        finally:
            if paused:
                gc.enable()
        try:
            self._run(commands)
        finally:
            if frozen:
                gc.unfreeze()

    def _run(self, commands) -> None:
        for cmd in commands:
            if self.quit_requested:
                break
            self.execute(cmd)


class ScriptNotBuiltError(ScriptError, NotBuiltError):
    """A script command whose capability is not built yet (located like a ScriptError)."""


def run_script(path, session: Session | None = None, **kwargs) -> Session:
    """Run a script file in ``session`` (a new Session by default) and return the session.

    Args:
        path: the script file.
        session: the session to run in.
        **kwargs: passed to ``Session(...)`` when a new one is made (params, stdout, progress).
    """
    session = session or Session(**kwargs)
    session.run_script(path)
    return session
