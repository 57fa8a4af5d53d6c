"""Dask clients for the batch: a ``LocalCluster`` with one single-threaded worker process
per core by default, or an existing scheduler; each job's numba threads are its
worker's share of its host's cores."""

from __future__ import annotations

import contextlib
import os
from collections import Counter

from ..errors import SurfelsError

INSTALL_HINT = "pip install 'surfels[batch]'"


def distributed():
    """The ``distributed`` module, or a SurfelsError saying how to install it."""
    try:
        import distributed as dd
    except ImportError:
        raise SurfelsError(f"surfels batch and parallel rendering need dask.distributed, which "
                           f"is not installed: {INSTALL_HINT}") from None
    return dd


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return os.cpu_count() or 1


@contextlib.contextmanager
def client(workers: int | None = None, scheduler: str | None = None, retries: int = 1):
    """Yield a ``distributed.Client``.

    Args:
        workers: worker processes of a new LocalCluster (default: one per core); each
            has one thread, and numba gets ``cores // workers`` threads (also set as
            NUMBA_NUM_THREADS in the workers' environment).
        scheduler: ``tcp://HOST:PORT`` of a running scheduler (``dask scheduler``)
            instead of a LocalCluster.
        retries: how often a LocalCluster's scheduler reruns a task whose worker died
            (``distributed.scheduler.allowed-failures``).
    """
    dd = distributed()
    if scheduler:
        try:
            c = dd.Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SurfelsError(f"cannot reach the Dask scheduler at {scheduler} ({exc}); start "
                               "one with 'dask scheduler' and workers with 'dask worker "
                               f"{scheduler}'") from None
        with c:
            yield c
        return
    import dask

    n = int(workers) if workers else cores()
    if n < 1:
        raise SurfelsError(f"--workers must be >= 1, got {n}")
    share = max(1, cores() // n)
    with dask.config.set({"distributed.scheduler.allowed-failures": max(0, int(retries))}):
        cluster = dd.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", env={"NUMBA_NUM_THREADS": str(share)},
                                  silence_logs=50)
        with cluster, dd.Client(cluster) as c:
            yield c


def numba_shares(c) -> dict[str, int]:
    """Worker address -> numba threads: its host's cores split over the threads of all
    the workers on that host."""
    info = c.scheduler_info(n_workers=-1)["workers"]
    host_cores = c.run(cores)
    threads = Counter()
    for w in info.values():
        threads[w.get("host")] += int(w.get("nthreads", 1))
    return {addr: max(1, int(host_cores.get(addr, 1)) // threads[w.get("host")])
            for addr, w in info.items()}


def dashboard(c) -> str | None:
    """The dashboard link of the client's scheduler, when it serves one (needs bokeh)."""
    try:
        services = c.scheduler_info().get("services", {})
    except Exception:  # noqa: BLE001 - no link is no error
        return None
    return c.dashboard_link if "dashboard" in services else None


def current_threads(shares: dict[str, int]) -> int | None:
    """On a worker: the numba share of the worker running this task."""
    try:
        from distributed import get_worker

        return shares.get(get_worker().address)
    except (ImportError, ValueError):
        return None
