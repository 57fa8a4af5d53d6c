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

import copy
import gc
import math
import operator
import os
import sys
from dataclasses import dataclass, fields
from enum import Enum
from pathlib import Path
from typing import Any, Callable, TextIO

import numpy as np

from .errors import (FileFormatError, NotBuiltError, ScriptError, SurfelsError,
                     ValidationError)
from .io.formats import BY_SUFFIX as FILE_FORMATS, suffix_of
from .params import Params
from .physics.neighbors import MAX_SIZE_RATIO
from .physics.simulation import Simulation
from .render.camera import Camera
from .script.commands import BUILTIN_COMMANDS, handler_for
from .script.commands import register_command, unregister_command  # noqa: F401 (re-export)
from .script.parser import Command, parse
from .system import COORDINATE_LIMIT, SIZE_RANGE, ParticleSystem

__all__ = ["LOADERS", "MacroSubmode", "MorphMode", "SAVERS", "Session",
           "SessionSnapshot", "reader_for", "register_command", "register_loader", "register_saver",
           "run_script", "writer_for"]


class MorphMode(str, Enum):
    """What the morph does (CORRESPOND MOPS_*; thesis Appendix A 4a-4d)."""

    OFF = "MOPS_OFF"
    MACRO = "MOPS_MACRO"
    MICRO = "MOPS_MICRO"
    BOTH = "MOPS_BOTH"


class MacroSubmode(str, Enum):
    """How the macro morph aligns (CORRESPOND PARAMETERS MOPS_MACRO; 4e). EIGEN is 1, RIGID 0."""

    EIGEN = "EIGEN"
    RIGID = "RIGID"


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
    from .io import load

    return load(path)


def _ply_save(system: ParticleSystem, path: Path) -> None:
    from .io import save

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
    from .script.commands import load_registrars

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


# ------------------------------------------------------------- snapshot
_SYS_ARRAYS = ParticleSystem._ARRAYS
_SCALARS = ("focus", "morph_mode", "macro_submode", "morph_target", "morph_epsilon", "grow",
            "stretch", "dynamics", "params", "paused", "quit_requested", "max_particles",
            "morph_run")
_get_scalars = operator.attrgetter(*_SCALARS)  # one C call for the tuple of values
_get_arrays = operator.attrgetter(*_SYS_ARRAYS)
# containers a command replaces or fills: snapshot keeps shallow copies (their items,
# seeds, frames and meshes, are never edited in place), so a failing command that added
# a seed, a frame list or a mesh leaves them as they were
_CONTAINERS = ("morph_seeds", "morph_frames", "meshes")
DEFAULT_MORPH_EPSILON = 0.03
"""eps of thesis §4.2.4 (``surfels.morph.params.MorphParams.epsilon``)."""


# What the built-in handler of a command can change, so that its transaction records only
# that and costs O(what the command changes):
# - "nothing": it only reads (no record);
# - "scalars": session flags, the params and the focus (FOCUS may add an empty system):
#   the record is the _SCALARS values, the system numbers and the simulations' flags;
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
BIG_SCRIPT = 10_000
"""Commands from which a parsed script is kept out of the garbage collector's scans while
it runs (``Session._parse_then_run``)."""
_PARAMS_MEMO: dict[tuple, Params] = {}
"""(params, sorted changes) -> the validated Params of ``Session.set_params``."""
MAX_SCRIPT_DEPTH = 64
"""Most scripts one SCRIPT chain may nest (a deeper chain is an error, not a crash)."""


@dataclass
class SessionSnapshot:
    """Everything ``Session.restore`` needs to put a session back; compares by value.

    ``owned``: the arrays are copies (``Session.snapshot``); otherwise they are the
    session's own arrays, which the command being undone did not write into, and
    ``history`` is None: the history is cut back to ``history_len`` lines. ``camera`` is
    None for a command that cannot move it.
    """

    systems: dict[int, tuple[ParticleSystem, dict[str, np.ndarray], float]]
    sims: dict[int, tuple[Simulation, int, list, bool]]
    scalars: dict[str, Any]
    camera: Camera | None
    history: list[str] | None
    history_len: int = 0
    owned: bool = True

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
        return (sims == o_sims and self.scalars == other.scalars
                and (self.camera is None) == (other.camera is None)
                and (self.camera is None or _camera_state(self.camera) == _camera_state(other.camera))
                and self.history == other.history)


def _camera_state(cam: Camera) -> tuple:
    return tuple((f.name, tuple(np.ravel(v)) if isinstance(v := getattr(cam, f.name), np.ndarray)
                  else v) for f in fields(cam) if f.compare)


class _NullProgress:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def update(self, done: int) -> None:
        """Report ``done`` of the total steps."""


ProgressFactory = Callable[[str, int], Any]


# --------------------------------------------------------------- Session
class Session:
    """Numbered particle systems, focus, modes, camera and params (DESIGN §5).

    Args:
        params: physics constants for every system (default ``Params()``).
        stdout: where PARTICLE NUMBER and other output go (default ``sys.stdout``).
        progress: ``factory(description, total)`` returning a context manager with
            ``update(done)``; the CLI passes a rich progress bar. Default: silent.

    Attributes:
        systems: {number: ParticleSystem}, numbered from 1.
        focus: number of the focused system.
        simulations: {number: Simulation}, created on demand.
        morph_mode: MorphMode (CORRESPOND MOPS_*).
        macro_submode: MacroSubmode (CORRESPOND PARAMETERS MOPS_MACRO).
        morph_target: destination system of MORPH, or None (the other system).
        morph_epsilon: eps of the morph, thesis §4.2.4 (CORRESPOND EPS; default 0.03).
        morph_seeds: seed pairs (``surfels.morph.correspond.Seed``) of CORRESPOND SEED.
        morph_run: the current morph as (Morph, source, destination, source version),
            or None (set by MORPH / COMPUTE CORRESPONDENCE, dropped by CORRESPOND SEED).
        morph_frames: the ParticleSystems VISUALIZE loaded.
        meshes: {system number: Mesh} of TRIANGULATE.
        ui: the running web UI (``surfels.ui.UIApp``) the UI command opened, or None;
            not part of snapshot/restore.
        grow, stretch: interpolation heuristics on/off (INTERPOLATION).
        dynamics: physics on/off (DYNAMICS).
        camera: the surfels.render Camera (CAMERA RESET puts it back to its start).
        paused: the STOP/GO flag a running morph reads.
        quit_requested: set by QUIT; a running script stops after that command.
        history: executed top-level command lines, replayable (file names absolute).
        max_particles: largest system a MAKE_* command may create (guards typos).
        base_dir: folder relative file names resolve against outside scripts.
        report_every: ANIMATE reports progress after every this many steps; the steps
            in between may run on the simulation's cell-sorted copy (default 8; the web
            UI, which redraws and takes clicks at each report, sets 1).
    """

    def __init__(self, params: Params | None = None, stdout: TextIO | None = None,
                 progress: ProgressFactory | None = None):
        self.systems: dict[int, ParticleSystem] = {}
        self.simulations: dict[int, Simulation] = {}
        self.focus = 1
        self.morph_mode = MorphMode.OFF
        self.macro_submode = MacroSubmode.EIGEN
        self.morph_target: int | None = None
        self.morph_epsilon = DEFAULT_MORPH_EPSILON
        self.morph_seeds: list = []
        self.morph_run: tuple | None = None
        self.morph_frames: list[ParticleSystem] = []
        self.meshes: dict[int, Any] = {}
        self.ui: Any = None
        self.grow = False
        self.stretch = False
        self.dynamics = True
        self.camera = Camera()
        self._params = params or Params()
        self.paused = False
        self.quit_requested = False
        self.history: list[str] = []
        self.max_particles = 5_000_000
        self.base_dir = Path.cwd()
        self.stdout = stdout
        self.progress_factory = progress
        self.report_every = 8
        self._script_stack: list[Path] = []
        self._depth = 0

    # -------------------------------------------------------------- state
    @property
    def params(self) -> Params:
        """Physics constants of every system."""
        return self._params

    @params.setter
    def params(self, value: Params) -> None:
        if not isinstance(value, Params):
            raise ValidationError(f"params must be a Params, got {type(value).__name__}")
        self._params = value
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
            sim = Simulation(sys_k, self._params)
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

    def snapshot(self) -> SessionSnapshot:
        """A deep copy of the state (systems, simulations' counters, flags, camera, history)."""
        return self._snapshot(owned=True)

    def _snapshot(self, owned: bool, camera: bool = True) -> SessionSnapshot:
        """The state; with ``owned`` False the arrays and history are not copied (the
        transaction of a ``COPY_FREE`` command), without ``camera`` not the camera."""
        return SessionSnapshot(
            systems={k: (s, {**{a: getattr(s, a).copy() if owned else getattr(s, a)
                                for a in _SYS_ARRAYS},
                             "looks": _copy_looks(s.looks_state()) if owned else s.looks_state()},
                         s.scale)
                     for k, s in self.systems.items()},
            sims={k: (sim, sim.iteration, list(sim.hooks), sim.dynamics)
                  for k, sim in self.simulations.items()},
            scalars={**{name: getattr(self, name) for name in _SCALARS},
                     **{name: copy.copy(getattr(self, name)) for name in _CONTAINERS}},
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
            sim.params = snap.scalars["params"]  # also drops the neighbor list
            self.simulations[k] = sim
        for name, value in snap.scalars.items():
            if name == "params":
                self._params = value
            elif name in _CONTAINERS:
                setattr(self, name, copy.copy(value))
            else:
                setattr(self, name, value)
        if snap.camera is not None:
            self.camera.__dict__.update(copy.deepcopy(snap.camera.__dict__))
        if snap.history is not None:
            self.history = list(snap.history)
        else:
            del self.history[snap.history_len:]

    # ----------------------------------------------------------- commands
    def _check_count(self, n: float, what: str) -> None:
        if n > self.max_particles:
            raise ValidationError(
                f"{what} would make about {n:.3g} particles, more than max_particles = "
                f"{self.max_particles:,}; use larger particles or raise Session.max_particles")

    def add_particles(self, new: ParticleSystem) -> np.ndarray:
        """Append ``new`` to the focused system (created if needed).

        An empty system takes ``new``'s scale; otherwise ``new`` is converted to the
        system's model units (world = model x scale).

        Args:
            new: the particles to add (not modified).

        Returns:
            (K,) indices of the added particles in the focused system.
        """
        if not (np.all(np.isfinite(new.positions)) and np.all(np.isfinite(new.normals))):
            raise ValidationError("the new particles have non-finite positions or normals "
                                  "(is the particle size far too large for the shape?)")
        if new.n:
            s = self.systems.get(self.focus)
            factor = new.scale / s.scale if s is not None and s.n else 1.0
            lo, hi = float(new.sizes.min()) * factor, float(new.sizes.max()) * factor
            if s is not None and s.n:
                have = s.size_range()  # kept by extend; sizes edited in place may make it
                if max(hi, have[1]) > MAX_SIZE_RATIO * min(lo, have[0]):  # stale: recount
                    s._size_bounds = None
                    have = s.size_range()
                lo, hi = min(lo, have[0]), max(hi, have[1])
            if hi > MAX_SIZE_RATIO * lo:
                raise ValidationError(
                    f"system {self.focus} would hold sizes from {lo:.3g} to {hi:.3g}, a ratio of "
                    f"{hi / lo:.3g}; the physics handles at most {MAX_SIZE_RATIO:g}")
        return self.system.extend(new)

    def default_surface(self, size: float = 1.0) -> np.ndarray:
        """DEFAULT s=: add the thesis' flat 10 x 10 sheet of ``size`` particles at the origin.

        Returns:
            Indices of the new particles in the focused system.
        """
        from .shapes import plane

        _check_shape_numbers("DEFAULT", size)
        return self.add_particles(plane(10, 10, size, params=self._params))

    def make_sphere(self, radius: float, size: float = 1.0, center=(0.0, 0.0, 0.0)) -> np.ndarray:
        """MAKE_SPHERE: add a sphere of ``radius`` covered by ``size`` particles."""
        from .shapes import rest_spacing, sphere

        _check_shape_numbers("MAKE_SPHERE", size, radius=radius)
        if np.isfinite(radius) and np.isfinite(size) and size > 0:
            a = rest_spacing(size, self._params)
            self._check_count(4 * np.pi * radius ** 2 / (np.sqrt(3) / 2 * a * a), "MAKE_SPHERE")
        return self.add_particles(sphere(radius, size, center, params=self._params))

    def make_torus(self, major: float, minor: float, size: float = 1.0,
                   center=(0.0, 0.0, 0.0)) -> np.ndarray:
        """MAKE_TORUS: add a torus about the z axis (tube ``minor`` around circle ``major``)."""
        from .shapes import rest_spacing, torus

        _check_shape_numbers("MAKE_TORUS", size, major=major, minor=minor)
        if all(np.isfinite(v) for v in (major, minor, size)) and size > 0:
            a = rest_spacing(size, self._params)
            rings = max(3.0, 2 * np.pi * abs(minor) / (np.sqrt(3) / 2 * a))
            self._check_count(rings * 2 * np.pi * (abs(major) + abs(minor)) / a, "MAKE_TORUS")
        return self.add_particles(torus(major, minor, size, center, params=self._params))

    def add_particle(self, position, normal=None, size: float = 1.0) -> int:
        """PARTICLE: add one particle; without a normal it copies the nearest particle's.

        Returns:
            Index of the new particle in the focused system.
        """
        index = self._append_particle(position, normal, size)
        if index is not None:
            return index
        from .shapes import particle
        from .system import check_coordinates

        pos = np.asarray(position, dtype=np.float64).reshape(-1)
        if pos.shape == (3,) and np.all(np.isfinite(pos)):
            check_coordinates("PARTICLE position", pos.reshape(1, 3))
        if normal is None:
            s = self.systems.get(self.focus)
            if s is not None and s.n and pos.shape == (3,) and np.all(np.isfinite(pos)):
                nearest = int(np.argmin(np.sum((s.positions - pos) ** 2, axis=1)))
                normal = s.normals[nearest]
            else:
                normal = (0.0, 0.0, 1.0)
        return int(self.add_particles(particle(pos, normal, size))[0])

    def _append_particle(self, position, normal, size) -> int | None:
        """``add_particle`` in O(1) without numpy checks, for its common case: three
        Python numbers, a normal of three or None, a size, added to a non-empty focused
        system at scale 1, all within the limits; None otherwise (the general path then
        adds the particle or words the error)."""
        s = self.systems.get(self.focus)
        if s is None or s.n == 0 or s.scale != 1.0 or not _three_numbers(position) \
                or not (normal is None or _three_numbers(normal)) or type(size) not in (float, int):
            return None
        pos = tuple(map(float, position))
        size = float(size)
        if not (all(abs(v) <= COORDINATE_LIMIT for v in pos) and SIZE_RANGE[0] <= size <= SIZE_RANGE[1]):
            return None  # a non-finite value fails these comparisons too
        lo, hi = s.size_range()
        if max(size, hi) > MAX_SIZE_RATIO * min(size, lo):
            return None
        if normal is None:
            nearest = int(np.argmin(np.sum((s.positions - pos) ** 2, axis=1)))
            normal = s.normals[nearest].tolist()
        nx, ny, nz = map(float, normal)
        if not (abs(nx) <= 1e150 and abs(ny) <= 1e150 and abs(nz) <= 1e150):
            return None  # huge or non-finite: the general path
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)  # as normalize_rows, bit for bit
        if norm < 1e-12:
            return None
        if abs(norm - 1.0) <= 1e-6:
            norm = 1.0
        return s.append_one(pos, (nx / norm, ny / norm, nz / norm), size)

    def particle_count(self) -> int:
        """PARTICLE NUMBER: particles in the focused system (0 if it does not exist)."""
        s = self.systems.get(self.focus)
        return 0 if s is None else s.n

    def delete_selected(self) -> int:
        """PARTICLE DELETE: delete the focused system's highlighted particles.

        Returns:
            How many were deleted.
        """
        from .edit import delete_selection

        s = self.systems.get(self.focus)
        if s is None or not s.selected.any():
            return 0
        return delete_selection(self.simulation())

    def focus_system(self, k: int) -> None:
        """FOCUS k: focus system k, creating it empty if it does not exist."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValidationError(f"systems are numbered from 1, got {k!r}")
        self._ensure(int(k))
        self.focus = int(k)

    def load(self, path) -> np.ndarray:
        """LOAD: add the particles of a file (PLY, or a registered suffix) to the focused system."""
        from .io.paths import regular_file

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

    def animate(self, iterations: int) -> None:
        """ANIMATE n: take n physics steps on every system (each in its own Simulation).

        The INTERPOLATION GROW / STRETCH toggles act during these steps (thesis §5.6).
        """
        from .growth import Interpolation, sync_interpolation

        def interpolation_present(sim):
            return any(isinstance(h, Interpolation) for h in sim.hooks)

        if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) \
                or iterations < 0:
            raise ValidationError(f"ANIMATE needs a whole number >= 0, got {iterations!r}")
        keys = [k for k, s in sorted(self.systems.items()) if s.n]
        total = int(iterations) * len(keys)
        with self.progress("ANIMATE", total) as bar:
            for j, k in enumerate(keys):
                done = j * int(iterations)
                sim = self.simulation(k)
                if self.grow or self.stretch or interpolation_present(sim):
                    sync_interpolation(sim, self.grow, self.stretch)
                sim.step(int(iterations), every=self.report_every,
                         callback=lambda d, _n, base=done: bar.update(base + d))

    def set_dynamics(self, on: bool) -> None:
        """DYNAMICS MOPS_ON / MOPS_OFF: turn the particle physics on or off."""
        self.dynamics = bool(on)
        for sim in self.simulations.values():
            sim.dynamics = self.dynamics

    def rotate(self, axis, angle_deg: float, center=None) -> None:
        """ROTATE AXIS: turn the focused system by ``angle_deg`` about ``axis`` through ``center``.

        Args:
            axis: (3,) axis direction.
            angle_deg: degrees, right-handed.
            center: (3,) point on the axis (default the origin).
        """
        from .system import rotation_matrix

        rot = rotation_matrix(axis, angle_deg)
        c = np.zeros(3) if center is None else np.asarray(center, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(c)):
            raise ValidationError("rotation center must be finite")
        s = self.systems.get(self.focus)
        if s is not None and s.n:
            s.apply_rotation(rot, c)

    def highlight(self, point, radius: float) -> int:
        """HIGHLIGHT x y z SIZE = r: select the focused system's particles within r of point.

        Returns:
            How many particles are selected.
        """
        p = np.asarray(point, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValidationError(f"HIGHLIGHT point must be three finite numbers, got {point!r}")
        from .system import check_coordinates

        check_coordinates("HIGHLIGHT point", p.reshape(1, 3))
        if not np.isfinite(radius) or radius < 0:
            raise ValidationError(f"HIGHLIGHT size must be finite and >= 0, got {radius}")
        s = self.systems.get(self.focus)
        if s is None:
            return 0
        s.selected = np.sum((s.positions - p) ** 2, axis=1) <= radius * radius
        return int(s.selected.sum())

    def select_all(self) -> None:
        """HIGHLIGHT ALL: select every particle of the focused system."""
        s = self.systems.get(self.focus)
        if s is not None:
            s.selected = np.ones(s.n, dtype=bool)  # a new array: see COPY_FREE

    def select_none(self) -> None:
        """HIGHLIGHT NONE: clear the focused system's selection."""
        s = self.systems.get(self.focus)
        if s is not None:
            s.selected = np.zeros(s.n, dtype=bool)

    def set_interpolation(self, heuristic: str, on: bool) -> None:
        """INTERPOLATION GROW|STRETCH MOPS_ON|MOPS_OFF: the gap-filling heuristics (thesis 5.6)."""
        h = str(heuristic).upper()
        if h not in ("GROW", "STRETCH"):
            raise ValidationError(f"interpolation heuristic must be GROW or STRETCH, got {heuristic!r}")
        setattr(self, h.lower(), bool(on))

    def set_morph_mode(self, mode) -> None:
        """CORRESPOND MOPS_OFF|MOPS_MACRO|MOPS_MICRO|MOPS_BOTH."""
        try:
            self.morph_mode = MorphMode(str(getattr(mode, "value", mode)).upper())
        except ValueError:
            raise ValidationError(f"morph mode must be one of "
                                  f"{', '.join(m.value for m in MorphMode)}, got {mode!r}") from None

    def set_macro_submode(self, submode) -> None:
        """CORRESPOND PARAMETERS MOPS_MACRO EIGEN|RIGID (1|0)."""
        value = str(getattr(submode, "value", submode)).upper()
        value = {"1": "EIGEN", "0": "RIGID"}.get(value, value)
        try:
            self.macro_submode = MacroSubmode(value)
        except ValueError:
            raise ValidationError(f"macro submode must be EIGEN (1) or RIGID (0), got {submode!r}") from None

    def set_morph_epsilon(self, epsilon: float) -> None:
        """CORRESPOND EPS e: the morph's eps (thesis §4.2.4); a morph in progress takes it
        at its next MORPH, a new one starts with it.

        Args:
            epsilon: fraction of the remaining difference a pair moves per iteration,
                finite, in (0, 1].
        """
        try:
            e = float(epsilon)
        except (TypeError, ValueError):
            raise ValidationError(f"the morph's eps must be a number, got {epsilon!r}") from None
        if isinstance(epsilon, bool) or not np.isfinite(e) or not 0 < e <= 1:
            raise ValidationError(f"the morph's eps must be a finite number in (0, 1] "
                                  f"(thesis default {DEFAULT_MORPH_EPSILON}), got {epsilon!r}")
        self.morph_epsilon = e

    def set_morph_target(self, k: int) -> None:
        """CORRESPOND TARGET k: system k is the destination of MORPH (it must exist)."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValidationError(f"systems are numbered from 1, got {k!r}")
        if k not in self.systems:
            raise ValidationError(f"system {k} does not exist; existing: "
                                  f"{', '.join(map(str, sorted(self.systems))) or 'none'}")
        self.morph_target = int(k)

    def morph_systems(self) -> tuple[int, int]:
        """(source, destination) numbers for MORPH (DESIGN §5).

        The source is the focused system; the destination is ``morph_target``
        (CORRESPOND TARGET k) or else the one other non-empty system.

        Raises:
            ValidationError: no destination can be told apart.
        """
        src = self.focus
        if src not in self.systems or self.systems[src].n == 0:
            raise ValidationError(f"the focused system {src} has no particles to morph")
        if self.morph_target is not None:
            if self.morph_target == src:
                raise ValidationError(f"the morph target is the focused system {src}; "
                                      "FOCUS the source or name another CORRESPOND TARGET")
            if self.morph_target not in self.systems:
                raise ValidationError(f"the morph target system {self.morph_target} no longer exists")
            return src, self.morph_target
        others = [k for k, v in sorted(self.systems.items()) if k != src and v.n]
        if len(others) != 1:
            why = "no other system has particles" if not others else f"systems {others} all could be"
            raise ValidationError(f"MORPH needs a destination: {why}; name it with CORRESPOND TARGET k")
        return src, others[0]

    def set_params(self, **changes: float) -> Params:
        """PHYSICS name = value ...: change physics constants (validated by Params).

        Params are immutable, so a change already made from the same params is reused
        (a script toggling a constant validates each combination once)."""
        key = (self._params, tuple(sorted((k, type(v).__name__, v) for k, v in changes.items())))
        try:
            new = _PARAMS_MEMO.get(key)
        except TypeError:  # an unhashable value: replace refuses it
            key, new = None, None
        if new is None:
            new = self._params.replace(**changes)
            if key is not None:
                if len(_PARAMS_MEMO) >= 256:
                    _PARAMS_MEMO.clear()
                _PARAMS_MEMO[key] = new
        self.params = new
        return self._params

    def stop(self) -> None:
        """STOP: pause a morph in progress (sets ``paused``)."""
        self.paused = True

    def go(self) -> None:
        """GO: resume a paused morph."""
        self.paused = False

    def quit(self) -> None:
        """QUIT: stop the running script(s) after this command."""
        self.quit_requested = True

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

    def _scalar_record(self) -> tuple:
        """What a "scalars" command (``UNDO_SCOPE``) can change: the _SCALARS values, the
        system numbers and each simulation's dynamics flag."""
        return ("scalars", tuple(self.systems), _get_scalars(self),
                [(sim, sim.dynamics) for sim in self.simulations.values()] if self.simulations else ())

    def _focused_record(self) -> tuple:
        """What a "focused" command (``UNDO_SCOPE``) can change: the focused system's arrays
        (references) and scale, and the system numbers."""
        s = self.systems.get(self.focus)
        return ("focused", tuple(self.systems), self.focus,
                None if s is None else (s, _get_arrays(s), s.scale, s.looks_state()))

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
            for name, value in zip(_SCALARS, undo[2]):
                if name == "params":
                    if self._params is not value:
                        self.params = value
                elif getattr(self, name) is not value:
                    setattr(self, name, value)
            for sim, dynamics in undo[3]:
                sim.dynamics = dynamics
            return
        k, saved = undo[2], undo[3]
        if saved is None:
            return
        obj, arrays, scale, looks = saved
        obj.set_looks_state(looks)
        if obj.scale != scale or any(getattr(obj, a) is not v for a, v in zip(_SYS_ARRAYS, arrays)):
            for a, v in zip(_SYS_ARRAYS, arrays):
                setattr(obj, a, v)
            obj.scale = scale
            obj.version += 1
            sim = self.simulations.get(k)
            if sim is not None:
                sim.params = sim.params  # drops its neighbor list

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
        from .script.parser import parse_file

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
            from .io.paths import regular_file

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


def _copy_looks(state: dict) -> dict:
    """A copy of ``ParticleSystem.looks_state()`` (the arrays copied)."""
    return {"colors": None if state["colors"] is None else state["colors"].copy(),
            "attributes": {k: v.copy() for k, v in state["attributes"].items()}}


def _same_looks(a: dict, b: dict) -> bool:
    """Whether two ``looks_state()`` hold equal colors and attributes."""
    if (a["colors"] is None) != (b["colors"] is None) or a["attributes"].keys() != b["attributes"].keys():
        return False
    return ((a["colors"] is None or np.array_equal(a["colors"], b["colors"]))
            and all(np.array_equal(v, b["attributes"][k]) for k, v in a["attributes"].items()))


def _three_numbers(v) -> bool:
    """A tuple or list of three plain ints or floats (no bools, arrays or strings)."""
    return type(v) in (tuple, list) and len(v) == 3 and all(type(x) in (float, int) for x in v)


def _check_shape_numbers(what: str, size: float, **lengths: float) -> None:
    """A MAKE_* command's size within ``SIZE_RANGE`` and its lengths within the coordinate
    limit, before any count is estimated from them (1e-320 would divide by zero)."""
    from .system import COORDINATE_LIMIT, SIZE_RANGE

    lo, hi = SIZE_RANGE
    if not (np.isfinite(size) and lo <= size <= hi):
        raise ValidationError(f"particle size {size:g} is out of range [{lo:g}, {hi:g}]")
    for name, v in lengths.items():
        if not (np.isfinite(v) and abs(v) <= COORDINATE_LIMIT):
            raise ValidationError(f"{what.lower().split('_')[1]} {name} {v:g} is beyond the "
                                  f"coordinate limit of +-{COORDINATE_LIMIT:g}")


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
