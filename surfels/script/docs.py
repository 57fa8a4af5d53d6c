"""The command reference of the script language, written once: README's command tables
and ``surfels run --help-commands`` are generated from it.

``APPENDIX_A`` and ``EXTENSIONS`` document the commands of the grammar (their handlers
are ``surfels.script.commands.COMMANDS`` and ``PLUGINS``); the words the other packages
register (the tools, MESH, RENDER, TRIANGULATE, ...) are documented by the ``help`` they
give ``register_command`` (``HELP``). ``tests/script/test_command_docs.py`` fails when a
command has no entry or README's tables differ from ``markdown(...)``; rewrite them with

    python -m surfels.script.docs README.md
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from pathlib import Path

from . import commands


@dataclass(frozen=True)
class CommandDoc:
    """One row of the reference.

    Attributes:
        syntax: the command's forms (shown joined by " / "); ``<x>`` is a value,
            ``[...]`` optional, ``A|B`` a choice.
        meaning: what it does (Markdown: code in backticks).
        example: one line that parses to the command (the tests parse it).
        names: the ``COMMANDS`` / ``PLUGINS`` keys the row documents.
    """

    syntax: tuple[str, ...]
    meaning: str
    example: str
    names: tuple[str, ...]


def _doc(syntax, meaning: str, example: str, *names: str) -> CommandDoc:
    forms = (syntax,) if isinstance(syntax, str) else tuple(syntax)
    return CommandDoc(forms, meaning, example, names or (forms[0].split()[0],))


APPENDIX_A: tuple[CommandDoc, ...] = (
    _doc("ANIMATE <n>", "take n physics steps on every system (each system settles on its own)",
         "ANIMATE 100"),
    _doc("CAMERA RESET", "put the camera back to its initial position and orientation",
         "CAMERA RESET", "CAMERA RESET"),
    _doc("COMPUTE CORRESPONDENCE", "compute the micro-morph correspondence (thesis 4.2)",
         "COMPUTE CORRESPONDENCE", "COMPUTE CORRESPONDENCE"),
    _doc("CORRESPOND MOPS_OFF|MOPS_MACRO|MOPS_MICRO|MOPS_BOTH",
         "morph / UI mode: none, macro only, micro only, both", "CORRESPOND MOPS_BOTH"),
    _doc("CORRESPOND PARAMETERS MOPS_MACRO <submode>",
         "macro submode: `EIGEN` (or `1`, principal axes) or `RIGID` (or `0`, vector alignment)",
         "CORRESPOND PARAMETERS MOPS_MACRO EIGEN", "CORRESPOND PARAMETERS"),
    _doc("DEFAULT s=<size>",
         "add the default 10 x 10 flat sheet of particles of that size, centred at the origin",
         "DEFAULT s=1"),
    _doc("DYNAMICS MOPS_ON|MOPS_OFF", "turn the particle physics on / off", "DYNAMICS MOPS_OFF"),
    _doc("FOCUS <k>", "focus system k (created empty if it does not exist)", "FOCUS 2"),
    _doc("HIGHLIGHT <x> <y> <z> SIZE = <r>",
         "select exactly the particles whose centres lie within r of the point",
         "HIGHLIGHT 0 0 4 SIZE = 1.5"),
    _doc("INTERPOLATION GROW|STRETCH MOPS_ON|MOPS_OFF",
         "turn the grow / stretch gap-filling heuristics on / off", "INTERPOLATION GROW MOPS_ON"),
    _doc('LOAD "<file>"',
         "add the particles of a file: a PLY particle file, or a mesh (.obj .stl .off .glb "
         ".gltf, a PLY with faces) or point set (.xyz .pts .txt) sampled at size 1 with 10 "
         "settling steps (`surfels.io.formats`; volumes: `VOLUME`)", 'LOAD "sphere.ply"'),
    _doc("MAKE_TORUS <major> <minor> [<x> <y> <z>] SIZE = <size>",
         "add a torus about the z axis, centred at the origin or at x y z",
         "MAKE_TORUS 4 1 SIZE = 0.5"),
    _doc("MAKE_SPHERE [<x> <y> <z>] s =<size> RADIUS_EQUAL <r>",
         "add a sphere of radius r, centred at the origin or at x y z",
         "MAKE_SPHERE 1 2 3 s =0.5 RADIUS_EQUAL 4"),
    _doc("MORPH <n>", "morph the focused system into the destination (thesis 4.0-4.3)",
         "MORPH 500"),
    _doc('MORPH "<base>" <n>',
         "morph, writing a frame every n iterations as `base_0000.ply`, `base_0001.ply`, ...",
         'MORPH "frames" 10'),
    _doc("PARTICLE <x> <y> <z> s=<size>",
         "add one particle; its normal is the nearest particle's (+z in an empty system)",
         "PARTICLE 1 2 3 s=0.5"),
    _doc("PARTICLE <x> <y> <z> <nx> <ny> <nz> s=<size>", "add one particle with that normal",
         "PARTICLE 1 2 3 0 0 1 s=0.5"),
    _doc("PARTICLE NUMBER", "print the number of particles of the focused system (stdout)",
         "PARTICLE NUMBER", "PARTICLE NUMBER"),
    _doc("PARTICLE DELETE", "delete the highlighted particles of the focused system",
         "PARTICLE DELETE", "PARTICLE DELETE"),
    _doc(("STOP", "GO"), "pause / resume a morph in progress", "STOP", "STOP", "GO"),
    _doc("QUIT", "stop the script (and every script including it); `surfels run` exits 0",
         "QUIT"),
    _doc("ROTATE AXIS <x> <y> <z> ANGLE <deg>",
         "rotate the focused system by deg degrees (right-handed) about the axis through the "
         "origin", "ROTATE AXIS 0 0 1 ANGLE 90"),
    _doc('SAVE "<file>"',
         "write the focused system (PLY: x y z nx ny nz size in world units, the scale in the "
         "header), atomically", 'SAVE "out.ply"'),
    _doc('SCRIPT "<file>"',
         "run another script; its relative names resolve against its own folder; a cycle is "
         "an error", 'SCRIPT "setup.surf"'),
    _doc("UI", "open the user interface", "UI"),
    _doc('VISUALIZE "<base>"', "cycle through cached morph frames", 'VISUALIZE "frames"'),
    _doc('VOLUME "<file>" s=<size> <0|1> <threshold> <iterations>',
         "sample a volume into particles, homogeneous (0) or heterogeneous (1, with the normal "
         "standard-deviation threshold), settle them", 'VOLUME "head.nii" s=0.5 1 0.1 100'),
)
"""The commands of the thesis' Appendix A."""

EXTENSIONS: tuple[CommandDoc, ...] = (
    _doc("ROTATE AXIS <x> <y> <z> ANGLE <deg> CENTER <cx> <cy> <cz>",
         "rotate about the axis through another point", "ROTATE AXIS 0 0 1 ANGLE 45 CENTER 1 2 3"),
    _doc(("HIGHLIGHT ALL", "HIGHLIGHT NONE"), "select every particle / clear the selection",
         "HIGHLIGHT NONE", "HIGHLIGHT ALL", "HIGHLIGHT NONE"),
    _doc("CORRESPOND TARGET <k>",
         "system k is the destination of MORPH (needed with three or more systems)",
         "CORRESPOND TARGET 2", "CORRESPOND TARGET"),
    _doc("CORRESPOND EPS <e>",
         "the morph's eps (thesis 4.2.4): the fraction of the remaining difference a "
         "correspondence pair closes per iteration, in (0, 1], default 0.03; a morph in "
         "progress takes it at its next `MORPH`", "CORRESPOND EPS 0.05", "CORRESPOND EPS"),
    _doc("CORRESPOND SEED <i> <j> [SWEEP <x> <y> <z> <x> <y> <z>]",
         "seed pair: particle i of the source with particle j of the destination, with "
         "optional sweep vectors", "CORRESPOND SEED 12 40 SWEEP 1 0 0 1 0 0", "CORRESPOND SEED"),
    _doc("PHYSICS <name> = <value> ...", "change physics constants (fields of `surfels.Params`)",
         "PHYSICS damping = 1.5 dt = 0.05"),
)
"""The commands the grammar adds beyond Appendix A."""

TABLES = {"appendix-a": APPENDIX_A, "extensions": EXTENSIONS}
"""README's generated tables by the name in their marker (``BEGIN``)."""


def registered() -> tuple[CommandDoc, ...]:
    """The words other packages register, one row each from their ``help``
    (``"SYNTAX: meaning"``), sorted by name."""
    commands.load_registrars()
    rows = []
    for name, text in sorted(commands.HELP.items()):
        syntax, _, meaning = text.partition(": ")
        rows.append(CommandDoc(tuple(s.strip() for s in syntax.split(" | ")), meaning, "",
                               (name,)))
    return tuple(rows)


def _cell(text: str) -> str:
    """``text`` in a Markdown table cell (a ``|`` escaped)."""
    return text.replace("|", "\\|")


def _code(form: str) -> str:
    return "`" + _cell(form) + "`"


def markdown(table: str) -> str:
    """README's table ``table`` ("appendix-a", "extensions" or "registered")."""
    if table == "registered":
        lines = ["| command | meaning |", "|---|---|"]
        lines += [f"| {' / '.join(map(_code, d.syntax))} | {_cell(d.meaning)} |"
                  for d in registered()]
    else:
        lines = ["| command | meaning | example |", "|---|---|---|"]
        lines += [f"| {' / '.join(map(_code, d.syntax))} | {_cell(d.meaning)} | {_code(d.example)} |"
                  for d in TABLES[table]]
    return "\n".join(lines) + "\n"


def plain_text() -> str:
    """Every command, one per line (``surfels run --help-commands``)."""
    out = []
    for title, rows in (("Appendix A commands", APPENDIX_A), ("Extensions", EXTENSIONS),
                        ("Commands of the other packages", registered())):
        out.append(f"{title}:")
        for d in rows:
            meaning = d.meaning.replace("`", "")
            for form in d.syntax:
                out.append(f"  {form}")
            if meaning:
                out.append(f"      {meaning}")
        out.append("")
    return "\n".join(out)


BEGIN = "<!-- commands: {} (generated from surfels/script/docs.py: python -m surfels.script.docs README.md) -->"
END = "<!-- end commands -->"
_BLOCK = re.compile(r"<!-- commands: ([a-z-]+) [^\n]*-->\n(.*?)<!-- end commands -->", re.S)


def readme_tables(text: str) -> dict[str, str]:
    """{table name: the table text} of the generated blocks of a README."""
    return {m.group(1): m.group(2) for m in _BLOCK.finditer(text)}


def update_readme(text: str) -> str:
    """``text`` with every generated block rewritten from the specs."""
    return _BLOCK.sub(lambda m: BEGIN.format(m.group(1)) + "\n" + markdown(m.group(1)) + END, text)


def main(argv: list[str] | None = None) -> int:
    """``python -m surfels.script.docs README.md``: rewrite the README's tables."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m surfels.script.docs README.md", file=sys.stderr)
        return 2
    path = Path(args[0])
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        print(f"{path}: cannot read it ({e.strerror or e})", file=sys.stderr)
        return 1
    new = update_readme(text)
    if new != text:
        from ..io.atomic import atomic_path

        with atomic_path(path) as tmp:
            Path(tmp).write_text(new, encoding="utf-8")
    print(f"{path}: {len(readme_tables(new))} command tables "
          f"{'rewritten' if new != text else 'up to date'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
