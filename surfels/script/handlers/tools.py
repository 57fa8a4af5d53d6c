"""The modeling tools and Edit-menu operations as script commands (PUSH_SPHERE, CLAMP,
CUT, ...; README "Script language"). Their handlers, usage lines and argument grammar sit
beside the tools in ``surfels.tools`` (``_HANDLERS``, ``_TOOL_HELP``, ``_TOOL_ARGS``);
this registers them, each with its parse-time check where it has one."""

from __future__ import annotations

from ... import tools
from ..commands import register_command

RUN_TIME_CHECKED = frozenset({"GROW_PARTICLES", "STRETCH_PARTICLES", "GROW_SIZE"})
"""Tool commands whose arguments only their handler checks (when it runs): the growth
commands, whose syntax ``surfels.tools`` keeps in their handlers."""


def register_script_commands() -> None:
    """Register the tool and Edit-menu commands with the script interpreter (README)."""
    for name, fn in tools._HANDLERS.items():
        check = tools._tool_args if name in tools._TOOL_ARGS else None
        register_command(name, fn, help=tools._TOOL_HELP[name], check=check)
