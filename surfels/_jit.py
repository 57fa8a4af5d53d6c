"""Kernels built twice from one source: serial for small problems, parallel for big ones.

numba compiles a ``parallel=True`` kernel two to four times slower than the same source
without it (each ``prange`` loop becomes a gufunc of its own, compiled and linked
apart), and on the few hundred to few thousand particles of ``surfels demo``, the tests
and an interactive session a serial loop is as fast: the work of one call (tens of
microseconds) is the order of the threads' start-up. A :class:`Twin` keeps both builds
of a kernel and calls the parallel one only from ``min_parallel`` items on and when numba
runs more than one thread; each build compiles (or loads from the cache) on its first
call, so a process that never sees a big problem never compiles the parallel one.

The two builds run the same loops over the same data: every kernel made a twin writes
each ``prange`` iteration's own results and reduces across iterations only integer
counts or maxima, so the serial build returns what the parallel one does, bit for bit
(tests/physics/test_twins.py). Which one runs changes the wall time only.
"""

from __future__ import annotations

import types
from typing import Callable

import numba
from numba import njit

__all__ = ["PARALLEL_MIN", "QUERY_PARALLEL_MIN", "Twin", "query_workers", "twin"]

PARALLEL_MIN = 4096
"""Default ``min_parallel``: items (particles, faces) from which a twin runs its
parallel build. Below it a call's work is too short for two threads to gain."""
QUERY_PARALLEL_MIN = 8192
"""Query points from which a ``cKDTree.query`` runs on every numba thread
(:func:`query_workers`): scipy starts its threads afresh on each call, about 0.3 ms on
this 2-core host, which a query of a few thousand points does not win back (2,000
points on a 2,200-particle tree: 0.76 ms on one thread, 1.0 ms on two)."""


def _renamed(fn, suffix: str):
    """A copy of the function ``fn`` (same code, globals, defaults and closure) whose
    qualified name ends with ``suffix``: numba names a kernel's cache files after the
    qualified name and keys them by signature and bytecode, not by the compile options,
    so the serial build needs its own name not to load the parallel build's code."""
    g = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__,
                           fn.__closure__)
    g.__kwdefaults__ = fn.__kwdefaults__
    g.__qualname__ = fn.__qualname__ + suffix
    g.__doc__ = fn.__doc__
    g.__module__ = fn.__module__
    return g


class Twin:
    """A numba kernel with a serial and a parallel build (see the module).

    Calling the twin runs the build :meth:`at` picks for ``size(*args)`` items.

    Attributes:
        serial: the build without ``parallel`` (``prange`` runs as ``range``).
        parallel: the ``parallel=True`` build.
        size: callable(*args) -> the number of items of a call.
        min_parallel: items from which the parallel build runs.
        py_func: the Python source function.
    """

    def __init__(self, fn: Callable, size: Callable[..., int], min_parallel: int = PARALLEL_MIN,
                 **options):
        self.py_func = fn
        self.size = size
        self.min_parallel = int(min_parallel)
        self.parallel = njit(parallel=True, **options)(fn)
        self.serial = njit(**options)(_renamed(fn, "__serial"))
        self.__doc__ = fn.__doc__
        self.__name__ = fn.__name__
        self.__qualname__ = fn.__qualname__
        self.__module__ = fn.__module__

    def at(self, n: int):
        """The build for a problem of ``n`` items: parallel from ``min_parallel`` items on
        when numba runs more than one thread, else serial."""
        if n >= self.min_parallel and numba.get_num_threads() > 1:
            return self.parallel
        return self.serial

    def __call__(self, *args):
        return self.at(self.size(*args))(*args)

    def __repr__(self) -> str:
        return f"<Twin {self.__module__}.{self.__qualname__} (parallel from {self.min_parallel})>"


def query_workers(points: int) -> int:
    """``workers`` for a ``cKDTree.query`` of ``points`` query points: numba's thread count
    from :data:`QUERY_PARALLEL_MIN` points on, else 1 (the answers are the same)."""
    return numba.get_num_threads() if points >= QUERY_PARALLEL_MIN else 1


def twin(size: Callable[..., int], min_parallel: int = PARALLEL_MIN, **options):
    """Decorator: ``@twin(size=lambda pos, *_: pos.shape[0], cache=True)`` makes a
    :class:`Twin` of the function with numba ``options`` (``parallel`` is the twin's)."""
    def wrap(fn):
        return Twin(fn, size, min_parallel, **options)
    return wrap
