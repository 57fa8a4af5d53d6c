"""numba's on-disk kernel cache: where it lives, and a word while it is being filled.

surfels' kernels are compiled with ``cache=True``. numba keeps the machine code in a
``__pycache__`` folder beside each source file or, where that folder cannot be written
(a package installed read-only, by root into a system site-packages or from a read-only
image), in the user's cache folder (``$XDG_CACHE_HOME/numba``, by default
``~/.cache/numba``). Where neither can be written numba would refuse to import the
kernels, so :func:`install` then points it at ``surfels-numba-<uid>`` in the temporary
directory. ``NUMBA_CACHE_DIR`` set by the user wins over all of these.

The first process that compiles a cached surfels kernel (an empty cache, or one made
stale by a new version) says so once, on stderr: :data:`MESSAGE`. Later processes load
the kernels from the cache and say nothing.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading

__all__ = ["MESSAGE", "fallback_cache_dir", "install", "writable"]

#: Printed (on stderr, once per process) when a cached kernel has to be compiled.
MESSAGE = "surfels: compiling numba kernels (first run only, about a minute)"

_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
_lock = threading.Lock()
_state = {"installed": False, "said": False}


def writable(folder: str) -> bool:
    """Whether ``folder`` exists or can be made, and a file can be created in it (the
    test numba makes before it caches anything there)."""
    try:
        os.makedirs(folder, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def _user_cache_dir() -> str:
    from numba.misc.appdirs import AppDirs

    return AppDirs(appname="numba", appauthor=False).user_cache_dir


def fallback_cache_dir(package_dir: str = _PACKAGE_DIR, user_dir: str | None = None,
                       can_write=writable) -> str | None:
    """The cache folder surfels must name for numba, or None when numba finds one itself.

    Args:
        package_dir: the surfels package folder (numba's first choice is a
            ``__pycache__`` in each of its sub-folders).
        user_dir: numba's user-wide cache folder (its second choice; default: the one
            numba computes).
        can_write: the writability test (replaceable in tests).

    Returns:
        None when the package's ``__pycache__`` or the user-wide folder can be written;
        else ``<tmp>/surfels-numba-<uid>``.
    """
    if can_write(os.path.join(package_dir, "__pycache__")):
        return None
    if can_write(user_dir if user_dir is not None else _user_cache_dir()):
        return None
    uid = os.getuid() if hasattr(os, "getuid") else os.getpid()
    return os.path.join(tempfile.gettempdir(), f"surfels-numba-{uid}")


def _say_once() -> None:
    with _lock:
        if _state["said"]:
            return
        _state["said"] = True
    print(MESSAGE, file=sys.stderr, flush=True)


def _is_cached_surfels_kernel(dispatcher) -> bool:
    module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
    cache = getattr(dispatcher, "_cache", None)
    return module.split(".")[0] == "surfels" and type(cache).__name__ != "NullCache"


def install() -> None:
    """Choose the cache folder (see the module) and listen for kernel compilations.

    Call before the kernels are defined (``surfels/__init__.py`` does); later calls do
    nothing.
    """
    with _lock:
        if _state["installed"]:
            return
        _state["installed"] = True
    import numba
    from numba.core import event

    if not os.environ.get("NUMBA_CACHE_DIR"):
        folder = fallback_cache_dir()
        if folder is not None and writable(folder):
            numba.config.CACHE_DIR = folder

    class _FirstCompile(event.Listener):
        def on_start(self, ev) -> None:
            data = ev.data or {}
            if not _state["said"] and _is_cached_surfels_kernel(data.get("dispatcher")):
                _say_once()

        def on_end(self, ev) -> None:
            pass

    event.register("numba:compile", _FirstCompile())
