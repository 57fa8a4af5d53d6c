"""The errors surfels raises. Every failure a user can cause is one of these."""

from __future__ import annotations


class SurfelsError(Exception):
    """Base class of every error surfels raises on bad input or bad state."""


class ValidationError(SurfelsError, ValueError):
    """An argument has the wrong shape, type, or a value out of range."""


class FileFormatError(SurfelsError):
    """A file could not be read: missing, unreadable, or malformed."""


class ScriptError(SurfelsError):
    """A script could not be parsed or a command in it failed.

    Attributes:
        file: the script's path (or ``"<string>"``).
        line: 1-based line number, or None.
        column: 1-based column number, or None.
    """

    def __init__(self, message: str, file: str = "<string>", line: int | None = None,
                 column: int | None = None):
        self.file = file
        self.line = line
        self.column = column
        self.message = message
        loc = file
        if line is not None:
            loc += f":{line}"
            if column is not None:
                loc += f":{column}"
        super().__init__(f"{loc}: {message}")


class NotBuiltError(SurfelsError):
    """A command is recognised but the capability behind it is not available yet."""


def one_line(text: str) -> str:
    """``text`` with its line breaks turned into spaces (errors are one line)."""
    return " ".join(str(text).split())
