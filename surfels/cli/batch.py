"""``surfels batch JOBS``: the jobs of a TOML or CSV file on Dask (local or a cluster)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Optional

import typer

from ..batch.jobs import KINDS, CommandLine
from .main import EXIT_NOT_CONVERGED, _error_code, app


@lru_cache(maxsize=1)
def job_commands() -> dict:
    """The click commands a batch job may run: ``surfels KIND`` for each of ``KINDS``."""
    import typer.main

    commands = typer.main.get_command(app).commands
    return {kind: commands[kind] for kind in KINDS}


SURFELS = CommandLine(job_commands, _error_code, EXIT_NOT_CONVERGED)
"""The surfels command line, as the batch runs it (the batch imports no CLI module)."""


@app.command(short_help="Run many sample/morph/mesh/render/run jobs on Dask.")
def batch(
    jobs: Path = typer.Argument(..., metavar="JOBS",
                                help="jobs file (.toml or .csv): per job a kind (sample, morph, "
                                     "mesh, render, run) and the command's arguments"),
    out: Optional[Path] = typer.Option(None, "--out", "-o", show_default="JOBS without its "
                                       "suffix", help="folder of the job folders"),
    workers: Optional[int] = typer.Option(None, "--workers", "-w", min=1,
                                          show_default="one per core",
                                          help="worker processes of the local cluster"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler",
                                            help="use a running Dask scheduler, "
                                                 "tcp://HOST:PORT (folders must be shared)"),
    force: bool = typer.Option(False, "--force", help="redo jobs whose record matches"),
    retries: int = typer.Option(1, "--retries", min=0,
                                help="reruns of a job whose worker died"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
) -> None:
    """Run every job of JOBS on a Dask cluster; each writes into its own folder.

    A job runs exactly as 'surfels KIND ARGS' would: input names resolve against JOBS's
    folder, output names land in the job's folder (OUT/NAME), written atomically with a
    record.json (inputs, parameters, version, figures, seconds). Jobs whose record
    matches (same kind, arguments, input files) are skipped unless --force. A failed
    job is recorded with its one-line error and the others go on. At the end: a
    summary table, also written as OUT/summary.csv. Exit status 1 if a job failed.
    """
    from rich.console import Console

    from ..batch.cluster import distributed
    from ..batch.runner import run_batch, summary_table
    from ..errors import SurfelsError

    distributed()  # says how to install it before anything runs
    if workers is not None and scheduler:
        raise typer.BadParameter("give --workers (a local cluster) or --scheduler, not both")
    result = run_batch(jobs, out=out, workers=workers, scheduler=scheduler, force=force,
                       retries=retries, quiet=quiet, console=Console(stderr=True),
                       command_line=SURFELS)
    Console().print(summary_table(result))
    print(f"summary: {result.summary}")
    if result.failed:
        raise SurfelsError(f"{result.failed} of {len(result.records)} jobs failed (errors in "
                           f"{result.summary})")
