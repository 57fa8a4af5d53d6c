"""The modeling tools and Edit-menu operations as script commands (PUSH_SPHERE, CLAMP,
CUT, ...; README "Script language"). Their handlers, usage lines and argument grammar sit
beside the tools in ``surfels.tools`` (``_HANDLERS``, ``_TOOL_HELP``, ``_TOOL_ARGS``);
this registers them, each with its parse-time check (``_CHECKS``)."""

from __future__ import annotations

from ... import tools
from ..commands import register_command


def register_script_commands() -> None:
    """Register the tool and Edit-menu commands with the script interpreter (README)."""
    for name, fn in tools._HANDLERS.items():
        register_command(name, fn, help=tools._TOOL_HELP[name], check=tools._CHECKS[name])
