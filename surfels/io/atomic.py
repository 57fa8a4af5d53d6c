"""Atomic file writes: a crash never leaves a half-written file (DESIGN §6).

A writer fills a temporary file beside the target, named
``.TARGET.surfels-PID-XXXXXXXX.SUFFIX`` (the writing process's id, 8 random characters,
the target's suffix so writers that pick a format by extension still work), and renames
it onto the target only when it is complete. So the old file is intact whatever happens.

What is left over:
- an exception, Ctrl-C (SIGINT) or SIGTERM: nothing. The temporary file is removed on
  the way out; for SIGTERM a handler (installed in the main thread when the default
  action is in place) removes every temporary file being written, then lets the signal
  kill the process as before (exit status 143);
- SIGKILL, a power cut: the temporary file stays. Its name says which process wrote it,
  so the next write into the same folder (at most every ``STALE_SCAN_SECONDS`` per
  folder) removes the temporary files whose process no longer exists.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import stat
import tempfile
import threading
import time
from pathlib import Path

from ..errors import SurfelsError
from .paths import describe

STALE_SCAN_SECONDS = 10.0
"""A folder is searched for stale temporary files at most this often (per process)."""
_STALE = re.compile(r"^\.(?P<target>.+)\.surfels-(?P<pid>\d+)-[a-z0-9_]{8}")
_LIVE: set[str] = set()  # temporary files being written by this process
_SCANNED: dict[str, float] = {}  # folder -> monotonic time of its last scan
_LOCK = threading.Lock()
_HANDLER_SET = False


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: someone else's live process
        return True
    return True


def clean_stale(folder) -> list[Path]:
    """Remove the temporary files of dead writers in ``folder``; return what went."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for e in entries:
        m = _STALE.match(e.name)
        if m is None or not e.is_file(follow_symlinks=False) or _alive(int(m.group("pid"))):
            continue
        with contextlib.suppress(OSError):
            os.unlink(e.path)
            removed.append(Path(e.path))
    return removed


def _maybe_clean(folder: Path) -> None:
    key = os.path.abspath(folder)
    now = time.monotonic()
    with _LOCK:
        if now - _SCANNED.get(key, -1e9) < STALE_SCAN_SECONDS:
            return
        _SCANNED[key] = now
    clean_stale(folder)


def _on_sigterm(signum, frame):  # pragma: no cover - runs in a dying process (tested by kill)
    for tmp in list(_LIVE):
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.kill(os.getpid(), signal.SIGTERM)


def install_sigterm_cleanup() -> bool:
    """Make SIGTERM remove the temporary files being written before the process dies.

    Only from the main thread and only over the default action (a handler someone else
    installed is kept). Called by every atomic write and by the ``surfels`` command.

    Returns:
        Whether the handler is in place.
    """
    global _HANDLER_SET
    if _HANDLER_SET:
        return True
    if threading.current_thread() is not threading.main_thread():
        return False
    try:
        if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
            return False
        signal.signal(signal.SIGTERM, _on_sigterm)
    except (ValueError, OSError, AttributeError):
        return False
    _HANDLER_SET = True
    return True


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None):
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The temporary file keeps the target's suffix (writers that pick the format by
    extension still work). On any exception, and on SIGTERM, the temporary file is
    removed and the target is left as it was.

    Args:
        path: the final file path.
        suffix: suffix of the temporary file (default: the target's suffix).

    Raises:
        SurfelsError: the target is a folder or another non-regular file, or its folder
            does not exist.
    """
    target = Path(path)
    try:
        mode = os.stat(target).st_mode
    except OSError:
        mode = None
    if mode is not None and not stat.S_ISREG(mode):
        raise SurfelsError(f"cannot write {target}: it is {describe(mode)}")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise SurfelsError(f"cannot write {target}: folder {parent} does not exist")
    install_sigterm_cleanup()
    _maybe_clean(parent)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.surfels-{os.getpid()}-",
                               suffix=suffix or target.suffix, dir=parent)
    os.close(fd)
    _LIVE.add(tmp)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    finally:
        _LIVE.discard(tmp)
