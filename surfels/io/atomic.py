"""Atomic file writes: a crash never leaves a half-written file (DESIGN §6)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from ..errors import SurfelsError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None):
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The temporary file keeps the target's suffix (writers that pick the format by
    extension still work). On any exception the temporary file is removed and the
    target is left as it was.

    Args:
        path: the final file path.
        suffix: suffix of the temporary file (default: the target's suffix).
    """
    target = Path(path)
    if target.is_dir():
        raise SurfelsError(f"cannot write {target}: it is a directory")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.exists():
        raise SurfelsError(f"cannot write {target}: folder {parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix or target.suffix,
                               dir=parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
