"""What each script command does: the handler table of the script language.

A handler is ``handler(session, command) -> None``: it reads ``command.args`` (parsed
and validated by parser.py) and makes ONE public API call, normally a ``Session``
method. ``Session.execute`` wraps every call: a handler that raises leaves the session
exactly as it was (snapshot/restore) and its error is reported as FILE:LINE:COL.

HOW TO PLUG IN A COMMAND
------------------------
Handlers are application code: they live in ``surfels/script/handlers/<domain>.py``
(morph, mesh, render, volume, sampling, tools) or ``surfels/ui``, and call the library;
no library module imports ``surfels.script`` or ``surfels.session``
(tests/test_architecture.py).

1. A command whose syntax the grammar already has (MORPH, COMPUTE CORRESPONDENCE,
   CORRESPOND SEED, VOLUME, VISUALIZE, UI, ...): either register at import time

       from surfels.script.commands import register_command
       register_command("MORPH", my_handler)          # same as surfels.session.register_command

   or, better (nothing has to import your module first), edit the one line of
   ``PLUGINS`` below to point at your function, ``"module.path:function"``; it is
   imported the first time the command runs. Until one of the two exists, the command
   stops with NotBuiltError naming the capability in ``CAPABILITIES``.

2. A NEW command word (e.g. ``SMOOTH 3 s=0.5 "x.ply" mode=fast``) needs no grammar
   edit: register it (``register_command("SMOOTH", handler, help="SMOOTH <n> ...")``,
   or a ``PLUGINS`` line) and it parses with the generic extension syntax
   ``WORD arg*``, arg = number | "string" | word | word = value. The handler gets
   ``command.args == {"positional": [3], "options": {"s": 0.5, ...}}`` (ints stay
   ints). Give it a parse-time check, ``register_command(..., check=fn)``:
   ``fn(command)`` validates the arguments without a session and raises
   ``command.error_at(word, "...")`` (located at that argument) or any
   ``surfels.errors`` error, so the parser stops the whole script before line 1 runs;
   the handler calls the same function for the values. Without a check the handler
   alone validates, when the command runs. The ``help`` is the command's entry in the
   reference (``surfels.script.docs``: README's tables, ``surfels run --help-commands``).

3. Files: LOAD and SAVE pick a reader/writer by suffix from ``surfels.session.LOADERS``
   and ``SAVERS``; add yours with ``surfels.session.register_loader(".obj", fn)`` /
   ``register_saver(".obj", fn)``.

4. Registration functions that do several of the above (new words, loaders, savers)
   go in ``REGISTRARS`` ("module:function"); each is called once, the first time the
   interpreter needs to know its commands or file types. A missing module or function
   is skipped (not built yet).

Long commands report progress through ``session.progress(description, total)``: a
context manager whose ``update(done)`` moves the CLI's rich bar (silent otherwise).

What a handler can use: ``session.system`` (the focused ParticleSystem),
``session.systems`` / ``session.simulation(k)``, ``session.morph_systems()`` (source,
destination for MORPH), ``session.morph_mode`` / ``macro_submode`` / ``grow`` /
``stretch`` / ``dynamics`` / ``params`` / ``camera``, ``session.paused`` (STOP/GO:
a morph loop should wait or stop while it is True), ``session.echo(text)`` for output,
``command.path()`` for file names. Add particles to the focused system with
``session.add_particles(system)`` (it reconciles ``scale``); edit systems in place
rather than replacing ``session.systems[k]``.

Argument table of the built-in commands (``command.name``: ``command.args``):

    ANIMATE                 iterations: int >= 0
    CAMERA RESET            -
    COMPUTE CORRESPONDENCE  -
    CORRESPOND              mode: "MOPS_OFF" | "MOPS_MACRO" | "MOPS_MICRO" | "MOPS_BOTH"
    CORRESPOND PARAMETERS   submode: "EIGEN" | "RIGID"  (1 | 0 are mapped)
    CORRESPOND TARGET       system: int >= 1
    CORRESPOND EPS          epsilon: float in (0, 1]
    CORRESPOND SEED         source, destination: int >= 0 (particle indices),
                            sweep_source, sweep_destination: (3,) floats or None
    DEFAULT                 size: float > 0
    DYNAMICS                on: bool
    FOCUS                   system: int >= 1
    HIGHLIGHT               center: (3,) floats, radius: float >= 0
    HIGHLIGHT ALL/NONE      -
    INTERPOLATION           heuristic: "GROW" | "STRETCH", on: bool
    LOAD, SAVE, SCRIPT, VISUALIZE   file: str (use command.path() to resolve it)
    MAKE_SPHERE             center: (3,), size: float > 0, radius: float > 0
    MAKE_TORUS              major, minor: float > 0, center: (3,), size: float > 0
    MORPH                   file: str | None, iterations: int >= 1
    PARTICLE                position: (3,), normal: (3,) | None, size: float > 0
    PARTICLE NUMBER/DELETE, STOP, GO, QUIT, UI   -
    PHYSICS                 params: {Params field: float}
    ROTATE                  axis: (3,) non-zero, angle: float (degrees), center: (3,) | None
    VOLUME                  file: str, size: float > 0, heterogeneous: bool,
                            threshold: float >= 0, iterations: int >= 0
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any, Callable

from ..errors import NotBuiltError, ValidationError

if TYPE_CHECKING:  # pragma: no cover
    from ..session import Session
    from .parser import Command

Handler = Callable[["Session", "Command"], None]


# ------------------------------------------------------------- built-ins
def _animate(s, c):
    s.animate(c.args["iterations"])


def _camera_reset(s, c):
    s.camera.reset()


def _correspond(s, c):
    s.set_morph_mode(c.args["mode"])


def _correspond_parameters(s, c):
    s.set_macro_submode(c.args["submode"])


def _correspond_eps(s, c):
    s.set_morph_epsilon(c.args["epsilon"])


def _correspond_target(s, c):
    s.set_morph_target(c.args["system"])


def _default(s, c):
    s.default_surface(c.args["size"])


def _dynamics(s, c):
    s.set_dynamics(c.args["on"])


def _focus(s, c):
    s.focus_system(c.args["system"])


def _highlight(s, c):
    s.highlight(c.args["center"], c.args["radius"])


def _highlight_all(s, c):
    s.select_all()


def _highlight_none(s, c):
    s.select_none()


def _interpolation(s, c):
    s.set_interpolation(c.args["heuristic"], c.args["on"])


def _load(s, c):
    s.load(c.path())


def _make_sphere(s, c):
    a = c.args
    s.make_sphere(a["radius"], a["size"], a["center"])


def _make_torus(s, c):
    a = c.args
    s.make_torus(a["major"], a["minor"], a["size"], a["center"])


def _particle(s, c):
    a = c.args
    s.add_particle(a["position"], a["normal"], a["size"])


def _particle_number(s, c):
    s.echo(str(s.particle_count()))


def _particle_delete(s, c):
    s.delete_selected()


def _stop(s, c):
    s.stop()


def _go(s, c):
    s.go()


def _quit(s, c):
    s.quit()


def _rotate(s, c):
    a = c.args
    s.rotate(a["axis"], a["angle"], a["center"])


def _save(s, c):
    s.save(c.path())


def _script(s, c):
    s.run_script(c.path(), display=_display(c), origin=c)


def _physics(s, c):
    s.set_params(**c.args["params"])


def _display(c) -> str:
    """How a nested script's name is shown in errors: beside the including script."""
    from pathlib import Path

    p = Path(c.args["file"]).expanduser()
    if p.is_absolute() or c.file.startswith("<"):
        return str(c.path())
    return str(Path(c.file).parent / p)


COMMANDS: dict[str, Handler] = {
    "ANIMATE": _animate,
    "CAMERA RESET": _camera_reset,
    "CORRESPOND": _correspond,
    "CORRESPOND PARAMETERS": _correspond_parameters,
    "CORRESPOND TARGET": _correspond_target,
    "CORRESPOND EPS": _correspond_eps,
    "DEFAULT": _default,
    "DYNAMICS": _dynamics,
    "FOCUS": _focus,
    "HIGHLIGHT": _highlight,
    "HIGHLIGHT ALL": _highlight_all,
    "HIGHLIGHT NONE": _highlight_none,
    "INTERPOLATION": _interpolation,
    "LOAD": _load,
    "MAKE_SPHERE": _make_sphere,
    "MAKE_TORUS": _make_torus,
    "PARTICLE": _particle,
    "PARTICLE NUMBER": _particle_number,
    "PARTICLE DELETE": _particle_delete,
    "STOP": _stop,
    "GO": _go,
    "QUIT": _quit,
    "ROTATE": _rotate,
    "SAVE": _save,
    "SCRIPT": _script,
    "PHYSICS": _physics,
}
"""Handlers by command name. ``register_command`` adds to it."""
BUILTIN_COMMANDS: dict[str, Handler] = dict(COMMANDS)
"""The built-in handlers as shipped: ``Session.execute`` records a light undo
(``surfels.session.UNDO_SCOPE``) only for a command still run by one of these."""

PLUGINS: dict[str, str] = {
    # command name            "module:function" imported on first use (edit your line)
    "COMPUTE CORRESPONDENCE": "surfels.script.handlers.morph:compute_correspondence",
    "CORRESPOND SEED": "surfels.script.handlers.morph:correspond_seed",
    "MORPH": "surfels.script.handlers.morph:morph",
    "VOLUME": "surfels.script.handlers.volume:volume_command",
    "VISUALIZE": "surfels.script.handlers.morph:visualize",
    "UI": "surfels.ui.script:ui",
}
"""Lazily imported handlers of the commands other modules build."""

REGISTRARS: list[str] = [
    "surfels.script.handlers.sampling:register_script_commands",  # MESH; LOAD meshes, points
    "surfels.script.handlers.tools:register_script_commands",  # PUSH_SPHERE, CUT, ... (tools)
    "surfels.script.handlers.mesh:register_script_commands",  # TRIANGULATE; SAVE "x.obj"
    "surfels.script.handlers.render:register_script_commands",  # RENDER
]
"""Functions called once (lazily) to register commands, loaders and savers."""
_called: set[str] = set()

CAPABILITIES: dict[str, str] = {
    "COMPUTE CORRESPONDENCE": "the micro correspondence of the morph (thesis 4.2.1-4.2.3)",
    "CORRESPOND SEED": "seed pairs of the morph correspondence (thesis 4.2.1)",
    "MORPH": "morphing (thesis 4.0-4.3)",
    "VOLUME": "volume sampling (thesis 7.0)",
    "VISUALIZE": "cycling through cached morph frames",
    "UI": "the web user interface",
}
"""What is missing when a command's handler is not available (NotBuiltError text)."""

HELP: dict[str, str] = {}
"""One-line syntax help of registered extension commands (shown by the README/CLI)."""

Check = Callable[["Command"], Any]
CHECKS: dict[str, Check] = {}
"""Parse-time checks of extension commands by name: ``check(command)`` validates the
arguments without a session and raises ``command.error_at(word, ...)`` (or any surfels
error) on bad input, so the parser stops a script before its line 1 runs."""


def register_command(name: str, handler: Handler, help: str | None = None,
                     check: Check | None = None) -> None:
    """Make ``name`` run ``handler(session, command)``.

    Args:
        name: the command word(s), e.g. ``"MORPH"`` or ``"CORRESPOND SEED"`` for a
            built-in syntax, or a new single word (``"SMOOTH"``) that then parses with
            the generic extension syntax.
        handler: the function; it replaces any previous handler of ``name``.
        help: one-line syntax and meaning, for new words.
        check: ``check(command)``, run by the parser on every ``name`` command of a
            script before any line runs (see ``CHECKS``); without one, a new word's
            arguments are only checked by its handler, when it runs.
    """
    key = " ".join(str(name).split()).upper()
    if not key or not callable(handler):
        raise ValidationError("register_command needs a command name and a callable handler")
    if " " in key and key not in COMMANDS and key not in PLUGINS:
        raise ValidationError(f"{name!r}: new commands are single words; multi-word commands "
                              "need a grammar rule in surfels/script/grammar.lark")
    if not all(ch.isalnum() or ch in "_ " for ch in key) or key[0].isdigit():
        raise ValidationError(f"{name!r} is not a valid command word")
    if check is not None and not callable(check):
        raise ValidationError(f"{name!r}: check must be callable")
    COMMANDS[key] = handler
    if help:
        HELP[key] = help
    if check is not None:
        CHECKS[key] = check
    else:
        CHECKS.pop(key, None)


def unregister_command(name: str) -> None:
    """Forget a handler added by ``register_command`` (built-ins come back on reload)."""
    key = " ".join(str(name).split()).upper()
    COMMANDS.pop(key, None)
    HELP.pop(key, None)
    CHECKS.pop(key, None)


def check_for(name: str) -> Check | None:
    """The parse-time check of ``name`` (``CHECKS``), or None; only for a command whose
    handler is still the one registered with it."""
    if not _called.issuperset(REGISTRARS):
        load_registrars()
    return CHECKS.get(name) if name in COMMANDS else None


def _import(target: str):
    """The object named by "module:attr", or None when the module or attr does not exist."""
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        missing = exc.name or ""
        if module_name == missing or module_name.startswith(missing + "."):
            return None
        raise
    return getattr(module, attr, None)


def load_registrars() -> None:
    """Call every REGISTRARS function not called yet (each once)."""
    for target in list(REGISTRARS):
        if target in _called:
            continue
        _called.add(target)
        fn = _import(target)
        if fn is not None:
            fn()


def extension_words() -> set[str]:
    """Single words that parse with the generic extension syntax."""
    load_registrars()
    return {k for k in (*COMMANDS, *PLUGINS) if " " not in k}


def handler_for(name: str) -> Handler:
    """The handler of ``name``: registered, else lazily imported from PLUGINS.

    Raises:
        NotBuiltError: the capability behind ``name`` does not exist yet.
    """
    if not _called.issuperset(REGISTRARS):
        load_registrars()
    handler = COMMANDS.get(name)
    if handler is not None:
        return handler
    target = PLUGINS.get(name)
    if target is None:
        raise NotBuiltError(f"{name}: no handler is registered for this command")
    fn = _import(target)
    if fn is None:
        raise NotBuiltError(f"{name}: {CAPABILITIES.get(name, name)} is not built yet")
    return fn
