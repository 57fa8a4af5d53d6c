"""Input paths: refuse what is not a regular file before anything reads it.

``/dev/zero``, a FIFO or a socket has no end a reader could rely on (a PLY header reader
waiting for a newline on /dev/zero grew to 5 GB), and a folder is not a file; every
reader in surfels goes through ``regular_file`` first, so each of these is a one-line
FileFormatError naming what the path is.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from ..errors import FileFormatError, ValidationError


def describe(mode: int) -> str:
    """What a non-regular file is, from its ``st_mode``."""
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a named pipe (FIFO)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def regular_file(path, what: str = "file", max_bytes: int | None = None) -> Path:
    """``path`` as a Path if it names a readable regular file (links followed).

    Args:
        path: the file.
        what: what the caller expects, for the message ("PLY file", "script", ...).
        max_bytes: refuse files larger than this (formats whose size a header may lie about).

    Raises:
        FileFormatError: ``PATH: no such file``, ``PATH: is a folder, not a <what>``, a
            FIFO, a device, a socket, unreadable, or too large.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise FileFormatError(f"{p}: no such file") from None
    except NotADirectoryError:
        raise FileFormatError(f"{p}: no such file (a parent is not a folder)") from None
    except OSError as exc:
        raise FileFormatError(f"{p}: cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise FileFormatError(f"{p}: is {describe(st.st_mode)}, not a {what}")
    if not os.access(p, os.R_OK):
        raise FileFormatError(f"{p}: cannot be read (permission denied)")
    if max_bytes is not None and st.st_size > max_bytes:
        raise FileFormatError(f"{p}: {st.st_size:,} bytes, more than the {max_bytes:,} a {what} "
                              "may have")
    return p


def not_the_input(output, input) -> None:
    """Refuse to write ``output`` over ``input`` (the same file, by any name or link).

    Writing there would replace the input with what was made from it (a mesh over its
    particle file), and the input would be lost.

    Raises:
        ValidationError: ``OUTPUT is INPUT``, with what to do instead.
    """
    out, inp = Path(output), Path(input)
    try:
        same = os.path.samefile(out, inp)       # (hard links too)
    except OSError:                            # (one of them does not exist)
        same = out.resolve() == inp.resolve()
    if same:
        raise ValidationError(f"{out}: is the input {inp}; writing there would replace it: "
                              "name another OUTPUT")
