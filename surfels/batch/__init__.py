"""Many jobs and clusters: ``surfels batch`` and parallel rendering on Dask's
``distributed`` (an optional extra: ``pip install 'surfels[batch]'``).

- ``jobs``: the jobs file (TOML or CSV), each job one CLI command with its own folder;
- ``execute``: one job on a worker, committed atomically with its ``record.json``;
- ``cluster``: the LocalCluster (one single-threaded worker per core) or a scheduler,
  and each worker's numba share of its host's cores;
- ``runner``: ``run_batch``, the progress bar and the summary (table and CSV);
- ``frames``: animation frames rendered on the workers through one fitted camera.

These modules import no CLI module: a job runs on the ``CommandLine`` it is handed, and
the CLI hands its own (``surfels.cli.batch.SURFELS``). ``run_batch`` here binds it.
"""

from __future__ import annotations

from . import runner
from .jobs import KINDS, CommandLine, Job, load_jobs
from .runner import BatchResult, summary_table

__all__ = ["KINDS", "BatchResult", "CommandLine", "Job", "load_jobs", "run_batch",
           "summary_table"]


def run_batch(jobs, out=None, workers: int | None = None, scheduler: str | None = None,
              force: bool = False, retries: int = 1, quiet: bool = True,
              console=None) -> BatchResult:
    """What ``surfels batch JOBS`` does: ``runner.run_batch`` on the surfels CLI's
    commands (see it for the arguments)."""
    from ..cli.batch import SURFELS

    return runner.run_batch(jobs, out=out, workers=workers, scheduler=scheduler, force=force,
                            retries=retries, quiet=quiet, console=console, command_line=SURFELS)
