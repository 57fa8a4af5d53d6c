"""The modeling tools and Edit-menu operations as script commands (PUSH_SPHERE, CLAMP,
CUT, ...; README "Script language"): their usage lines (``_TOOL_HELP``), argument grammar
(``_TOOL_ARGS``), handlers (``_HANDLERS``) and parse-time checks (``_CHECKS``), over the
library's tools in ``surfels.tools``; ``register_script_commands`` registers them."""

from __future__ import annotations

import math

from ...tools import (Clamp, PushSphere, SelectSphere, cool_selection, cut, drag, grow,
                      growth_region, heat_selection, interpolation_of, orient_selection,
                      select_all, select_none, stretch, sweep, sync_interpolation,
                      unorient_selection)
from ..commands import register_command


_TOOL_HELP = {
    "SELECT_SPHERE": "SELECT_SPHERE x y z RADIUS r [TO x y z STEPS n]: select the particles "
                     "inside the sphere (swept to TO over n steps)",
    "PUSH_SPHERE": "PUSH_SPHERE x y z RADIUS r TO x y z STEPS n: push a sphere through the "
                   "surface over n animation steps",
    "GROW_SPHERE": "GROW_SPHERE x y z RADIUS r TO x y z STEPS n s=<size>: push, filling the "
                   "gaps on the sphere with size-s particles",
    "CLAMP": "CLAMP x y z RADIUS r TO x y z STEPS n [TURN ax ay az ANGLE deg]: grab the "
             "particles inside and move them rigidly; they stay held until RELEASE",
    "RELEASE": "RELEASE: let go of every clamp",
    "CUT": "CUT x y z TO x y z [UP nx ny nz] [DEPTH d] [GAP g]: knife cut along the stroke; "
           "the rip never heals, and TRIANGULATE, SAVE \"x.obj\" and RENDER mesh=on leave it open",
    "DRAG": "DRAG fx fy fz STEPS n: push the selected particles with a force for n steps",
    "HEAT": "HEAT [SPREAD k]: heat the selection and neighbors within k natural spacings",
    "COOL": "COOL [ALL]: freeze the selection (ALL: every particle)",
    "UNORIENT": "UNORIENT: only Lennard-Jones acts on the selection (a crease)",
    "ORIENT": "ORIENT: the orientation potentials act on the selection again",
    "SELECT": "SELECT ALL|NONE: select every particle / clear the selection",
    "GROW_PARTICLES": "GROW_PARTICLES [n] [s=<size>]: n growing passes around the selection, "
                      "the grown particles joining it (size: the parents' when omitted)",
    "STRETCH_PARTICLES": "STRETCH_PARTICLES [n]: n stretching passes over the active particles",
    "GROW_SIZE": "GROW_SIZE s=<size> | GROW_SIZE PARENT: particle size INTERPOLATION GROW uses",
}


def _error(command, word, message: str):
    """``command.error_at(word, message)``: the error located at the argument (a command
    without positions, such as GROW_PARTICLES' remainder, locates it at the command)."""
    at = getattr(command, "error_at", None)
    return at(word, message) if at is not None else command.error(message)


def _parse_args(command, head: int, keywords: dict[str, int]):
    """Split an extension command's arguments: ``head`` leading numbers, then KEYWORD values.

    Args:
        command: the parsed Command (``args = {"positional": [...], "options": {...}}``).
        head: how many numbers come first.
        keywords: {KEYWORD: how many numbers follow it}; ``keyword = value`` options are
            accepted for the one-number keywords too.

    Returns:
        (head values list, {KEYWORD: list of values}).
    """
    pos = list(command.args.get("positional", []))
    opts = {str(k).upper(): v for k, v in command.args.get("options", {}).items()}
    name = command.name

    def number(v, what):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise _error(command, v, f"{name}: expected a number for {what}, got {v!r}")
        return float(v)

    if len(pos) < head:
        raise command.error(f"{name}: expected {head} numbers first; usage: {_TOOL_HELP[name]}")
    first = [number(v, "the position") for v in pos[:head]]
    found: dict[str, list] = {}
    k = head
    while k < len(pos):
        word = pos[k]
        key = str(word).upper() if isinstance(word, str) else None
        if key not in keywords:
            raise _error(command, word, f"{name}: unexpected {word!r}; usage: {_TOOL_HELP[name]}")
        count = keywords[key]
        vals = pos[k + 1:k + 1 + count]
        if len(vals) < count:
            raise _error(command, word,
                         f"{name}: {key} needs {count} number(s); usage: {_TOOL_HELP[name]}")
        found[key] = [number(v, key) for v in vals]
        k += 1 + count
    for key, v in opts.items():
        if key in ("S", "SIZE"):
            found["S"] = [number(v, "s")]
        elif keywords.get(key) == 1:
            found[key] = [number(v, key)]
        else:
            raise _error(command, key, f"{name}: unknown option {key.lower()}=; "
                                       f"usage: {_TOOL_HELP[name]}")
    return first, found


_TOOL_ARGS: dict[str, tuple[int, dict[str, int], tuple[str, ...]]] = {
    # name: (leading numbers, {KEYWORD: numbers after it}, required keywords)
    "SELECT_SPHERE": (3, {"RADIUS": 1, "TO": 3, "STEPS": 1}, ("RADIUS",)),
    "PUSH_SPHERE": (3, {"RADIUS": 1, "TO": 3, "STEPS": 1}, ("RADIUS", "TO", "STEPS")),
    "GROW_SPHERE": (3, {"RADIUS": 1, "TO": 3, "STEPS": 1}, ("RADIUS", "TO", "STEPS", "S")),
    "CLAMP": (3, {"RADIUS": 1, "TO": 3, "STEPS": 1, "TURN": 3, "ANGLE": 1},
              ("RADIUS", "TO", "STEPS")),
    "RELEASE": (0, {}, ()),
    "CUT": (3, {"TO": 3, "UP": 3, "DEPTH": 1, "GAP": 1}, ("TO",)),
    "DRAG": (3, {"STEPS": 1}, ("STEPS",)),
    "HEAT": (0, {"SPREAD": 1}, ()),
    "COOL": (0, {"ALL": 0}, ()),
    "UNORIENT": (0, {}, ()),
    "ORIENT": (0, {}, ()),
    "SELECT": (0, {"ALL": 0, "NONE": 0}, ()),
}
"""The argument grammar of the tool commands, which both their parse-time check and
their handler read (``_tool_args``)."""


def _tool_args(command):
    """A tool command's arguments, checked without a session (its parse-time check).

    Returns:
        (the leading numbers, {KEYWORD: values}) of ``_parse_args``.

    Raises:
        ScriptError: an unknown or misspelled keyword or option, a missing required one,
            a value that is not a number, STEPS that is not a whole number >= 1.
    """
    name = command.name
    head, keywords, required = _TOOL_ARGS[name]
    first, found = _parse_args(command, head, keywords)
    if name == "SELECT_SPHERE" and "TO" in found:
        required = required + ("STEPS",)
    for key in required:
        if key not in found:
            what = {"S": "s=<size>", "TO": "TO x y z", "RADIUS": "RADIUS r",
                    "STEPS": "STEPS n"}[key]
            raise command.error(f"{name}: {what} is required; usage: {_TOOL_HELP[name]}")
    if "STEPS" in found:
        _steps(command, found)
    for key, least in (("RADIUS", 0.0), ("DEPTH", 0.0), ("S", 0.0), ("GAP", None)):
        v = found[key][0] if key in found else None   # located at the keyword, not at col 1
        if v is not None and not (math.isfinite(v) and (v > least if least is not None else v >= 0)):
            word = "s" if key == "S" else key
            raise _error(command, key, f"{name}: {word} must be {'>' if least is not None else '>='}"
                                       f" 0, got {v:g}; usage: {_TOOL_HELP[name]}")
    if name == "SELECT" and len(found) != 1:
        raise command.error(f"SELECT: say ALL or NONE; usage: {_TOOL_HELP['SELECT']}")
    return first, found


def _steps(command, found) -> int:
    n = found["STEPS"][0]
    if n != int(n) or n < 1:
        raise _error(command, "STEPS",
                     f"{command.name}: STEPS must be a whole number >= 1, got {n:g}")
    return int(n)


def _sim(session):
    sim = session.simulation()
    sync_interpolation(sim, getattr(session, "grow", False), getattr(session, "stretch", False))
    return sim


def _sphere_command(session, command):
    name = command.name
    first, found = _tool_args(command)
    radius = found["RADIUS"][0]
    sim = _sim(session)
    if name == "SELECT_SPHERE":
        tool = SelectSphere(first, radius)
        if "TO" in found:
            sweep(sim, tool, found["TO"], _steps(command, found), freeze_rest=False)
        else:
            tool.apply(sim.system)
        return
    size = found["S"][0] if name == "GROW_SPHERE" else None
    tool = PushSphere(first, radius, grow_size=size)
    sweep(sim, tool, found["TO"], _steps(command, found))


def _clamp_command(session, command):
    first, found = _tool_args(command)
    turn = None
    if "TURN" in found:
        turn = (found["TURN"], found.get("ANGLE", [0.0])[0])
    sim = _sim(session)
    clamp = Clamp(first, found["RADIUS"][0])
    if clamp.grab(sim).size == 0:
        sim.hooks.remove(clamp)
        raise command.error("CLAMP: no particle inside the clamp's sphere")
    sweep(sim, clamp, found["TO"], _steps(command, found), turn=turn)


def _release_command(session, command):
    _tool_args(command)
    sim = session.simulation()
    for h in [h for h in sim.hooks if isinstance(h, Clamp)]:
        h.release(sim)


def _cut_command(session, command):
    first, found = _tool_args(command)
    sim = _sim(session)
    if sim.system.n == 0:
        raise command.error("CUT: the focused system has no particles")
    cut(sim, first, found["TO"], found.get("UP"), found.get("DEPTH", [None])[0],
        found.get("GAP", [1.0])[0])


def _drag_command(session, command):
    first, found = _tool_args(command)
    sim = _sim(session)
    if not sim.system.selected.any():
        raise command.error("DRAG: nothing is selected (HIGHLIGHT or SELECT_SPHERE first)")
    hook = drag(sim, first, steps=_steps(command, found))
    try:
        sim.step(hook.steps)
    finally:
        if hook in sim.hooks:
            sim.hooks.remove(hook)


def _heat_command(session, command):
    _, found = _tool_args(command)
    heat_selection(session.simulation(), found.get("SPREAD", [None])[0])


def _cool_command(session, command):
    _, found = _tool_args(command)
    sim = session.simulation()
    if "ALL" in found:
        sim.cool()
    else:
        cool_selection(sim)


def _unorient_command(session, command):
    _tool_args(command)
    unorient_selection(session.system)


def _orient_command(session, command):
    _tool_args(command)
    orient_selection(session.system)


def _select_command(session, command):
    _, found = _tool_args(command)
    (select_all if "ALL" in found else select_none)(session.system)


def _passes(command):
    pos = command.args.get("positional", [])
    if not pos:
        return 1, pos
    n = pos[0]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise command.error(f"{command.name}: the number of passes must be a whole number >= 1")
    return n, pos[1:]


def _grow_args(command):
    """GROW_PARTICLES' arguments, checked without a session: (passes, size or None)."""
    n, rest = _passes(command)
    fake = type("C", (), {"args": {"positional": rest, "options": command.args.get("options", {})},
                          "name": command.name, "error": command.error,
                          "error_at": getattr(command, "error_at", None)})
    _, found = _parse_args(fake, 0, {})
    size = found.get("S", [None])[0]
    if size is not None and not (isinstance(size, (int, float)) and math.isfinite(size) and size > 0):
        raise command.error(f"GROW_PARTICLES: s (the growth size) must be > 0, got {size!r}; "
                            f"usage: {_TOOL_HELP['GROW_PARTICLES']}")
    return n, size


def _grow_command(session, command):
    n, size = _grow_args(command)
    system = session.system
    region = growth_region(system, size)  # the grown particles join the selection
    for _ in range(n):
        if grow(system, size=size, select_new=True, within=region).size == 0:
            break


def _stretch_args(command) -> int:
    """STRETCH_PARTICLES' arguments, checked without a session: the passes."""
    n, rest = _passes(command)
    if rest or command.args.get("options"):
        raise command.error(f"STRETCH_PARTICLES: unexpected arguments; usage: "
                            f"{_TOOL_HELP['STRETCH_PARTICLES']}")
    return n


def _stretch_command(session, command):
    for _ in range(_stretch_args(command)):
        if stretch(session.system).size == 0:
            break


def _grow_size_args(command):
    """GROW_SIZE's argument, checked without a session: the size, or None for PARENT."""
    pos = command.args.get("positional", [])
    opts = {str(k).upper(): v for k, v in command.args.get("options", {}).items()}
    if [str(p).upper() for p in pos] == ["PARENT"] and not opts:
        return None
    v = opts.get("S", opts.get("SIZE"))
    if pos or v is None or isinstance(v, bool) or not isinstance(v, (int, float)):
        raise command.error(f"GROW_SIZE: usage: {_TOOL_HELP['GROW_SIZE']}")
    if not (math.isfinite(v) and v > 0):
        raise command.error(f"GROW_SIZE: s must be > 0, got {v!r}; usage: {_TOOL_HELP['GROW_SIZE']}")
    return float(v)


def _grow_size_command(session, command):
    size = _grow_size_args(command)
    interpolation_of(_sim(session)).grow_size = size


_HANDLERS = {
    "SELECT_SPHERE": _sphere_command, "PUSH_SPHERE": _sphere_command,
    "GROW_SPHERE": _sphere_command, "CLAMP": _clamp_command, "RELEASE": _release_command,
    "CUT": _cut_command, "DRAG": _drag_command, "HEAT": _heat_command, "COOL": _cool_command,
    "UNORIENT": _unorient_command, "ORIENT": _orient_command, "SELECT": _select_command,
    "GROW_PARTICLES": _grow_command,
    "STRETCH_PARTICLES": _stretch_command, "GROW_SIZE": _grow_size_command,
}

_CHECKS = {**{name: _tool_args for name in _TOOL_ARGS}, "GROW_PARTICLES": _grow_args,
           "STRETCH_PARTICLES": _stretch_args, "GROW_SIZE": _grow_size_args}
"""The parse-time check of every tool command: it reads the arguments as the handler does,
without a session."""


def register_script_commands() -> None:
    """Register the tool and Edit-menu commands with the script interpreter (README)."""
    for name, fn in _HANDLERS.items():
        register_command(name, fn, help=_TOOL_HELP[name], check=_CHECKS[name])
