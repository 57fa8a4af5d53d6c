"""The script language of thesis Appendix A: grammar (grammar.lark), parser, handlers.

``parse(text, file, base_dir) -> [Command]`` and ``parse_file(path)`` read scripts;
``Session.execute`` / ``Session.run_script`` run them; ``register_command`` plugs a
handler in (see commands.py for the mechanism and the argument table).
"""

from .commands import register_command, unregister_command
from .parser import Command, parse, parse_file

__all__ = ["Command", "parse", "parse_file", "register_command", "unregister_command"]
