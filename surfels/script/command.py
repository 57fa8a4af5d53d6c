"""``Command``: one parsed script command, what the parser makes and a handler reads."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ScriptError


@dataclass(frozen=True)
class Command:
    """One parsed script command.

    Attributes:
        name: canonical command name, the key of the handler table in commands.py
            (e.g. ``"MAKE_SPHERE"``, ``"CORRESPOND PARAMETERS"``, ``"PARTICLE NUMBER"``,
            or an extension word such as ``"SMOOTH"``).
        args: the command's arguments by name (see the table in commands.py);
            extension commands get ``{"positional": [...], "options": {...}}``.
        text: the command as written (comment stripped).
        file: the script it came from (as displayed in errors).
        line, column: 1-based position of the command's first character.
        base_dir: folder that relative file names in this command resolve against.
        file_span: (start, end) offsets in ``text`` of the quoted file name, if any.
    """

    name: str
    args: dict[str, Any] = field(default_factory=dict)
    text: str = ""
    file: str = "<string>"
    line: int = 1
    column: int = 1
    base_dir: Path = field(default_factory=Path.cwd)
    file_span: tuple[int, int] | None = None

    def path(self, key: str = "file") -> Path:
        """The file argument ``key`` resolved against ``base_dir`` (absolute paths kept)."""
        p = Path(self.args[key]).expanduser()
        return Path(os.path.abspath(p if p.is_absolute() else self.base_dir / p))

    def error(self, message: str) -> ScriptError:
        """A ScriptError located at this command."""
        return ScriptError(message, self.file, self.line, self.column)

    def error_at(self, word, message: str) -> ScriptError:
        """A ScriptError located at ``word``: the first argument of this command written
        that way (case-insensitive; an option ``word=...`` by its name; quoted text is
        skipped), or at the command when no argument is."""
        target = str(word).lower()
        for m in _ARG_RE.finditer(self.text):
            if m.start() == 0 or m.group(0).startswith('"'):
                continue  # the command word itself, a file name
            if m.group(0).lower() == target or _numbers_equal(m.group(0), word):
                return ScriptError(message, self.file, self.line, self.column + m.start())
        return self.error(message)

    def replayable_text(self) -> str:
        """``text`` with a relative file name replaced by its absolute path."""
        if self.file_span is None or "file" not in self.args or self.args["file"] is None:
            return self.text
        a, b = self.file_span
        return f'{self.text[:a]}"{self.path().resolve()}"{self.text[b:]}'


_ARG_RE = re.compile(r'"[^"]*"|[^\s="#]+')
"""An argument of an extension command as written: a quoted string, or a word or number
(``=`` and comments apart)."""


def _numbers_equal(text: str, value) -> bool:
    """Whether the argument ``text`` is the number ``value`` (``error_at`` of a number)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return float(text) == float(value)
    except ValueError:
        return False


_set = object.__setattr__


def _command(name, args, text, file, line, column, base_dir, file_span) -> Command:
    """``Command(...)`` without the frozen dataclass's keyword __init__ (a quarter of a
    line's parse); every field set in their order, so the object keeps its compact
    layout (a field added to Command must be added here: a test checks)."""
    cmd = object.__new__(Command)
    _set(cmd, "name", name)
    _set(cmd, "args", args)
    _set(cmd, "text", text)
    _set(cmd, "file", file)
    _set(cmd, "line", line)
    _set(cmd, "column", column)
    _set(cmd, "base_dir", base_dir)
    _set(cmd, "file_span", file_span)
    return cmd
