"""``surfels batch``: every job of a jobs file on a Dask cluster, one progress bar, a
summary table (also written as CSV)."""

from __future__ import annotations

import csv
import io
import json
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import one_line
from ..io.atomic import atomic_path
from .cluster import client, current_threads, dashboard, numba_shares
from .execute import DONE, clean_work, prepare, run_job, surfels_version
from .jobs import CommandLine, Job, load_jobs

SUMMARY = "summary.csv"
"""The summary's file name in the folder of the job folders."""
SUMMARY_FIELDS = ("name", "kind", "status", "seconds", "figures", "error", "folder")


@dataclass
class BatchResult:
    """What a batch did.

    Attributes:
        records: one record per job, in file order (a skipped job's is its old record
            with ``status`` "skipped").
        rows: the summary rows (``SUMMARY_FIELDS``), one per job.
        summary: the CSV summary's path.
        dashboard: the Dask dashboard link, or None.
    """

    records: list[dict]
    rows: list[dict]
    summary: Path
    dashboard: str | None

    def count(self, status: str) -> int:
        return sum(r["status"] == status for r in self.records)

    @property
    def failed(self) -> int:
        return self.count("failed")


def _task(job: Job, key: str, version: str, shares: dict, command_line: CommandLine) -> dict:
    """The Dask task of a job (runs on a worker)."""
    return run_job(job, key, version, current_threads(shares), command_line=command_line)


def run_batch(jobs, out=None, workers: int | None = None, scheduler: str | None = None,
              force: bool = False, retries: int = 1, quiet: bool = True,
              console=None, *, command_line: CommandLine) -> BatchResult:
    """Run the jobs of a jobs file on a command line; skip those whose record matches.
    (``surfels.batch.run_batch`` is this on the surfels CLI.)

    Args:
        jobs: the jobs file (.toml or .csv) or a list of ``Job``.
        out: folder of the job folders (default: see ``load_jobs``).
        workers: LocalCluster worker processes (default: one per core).
        scheduler: ``tcp://HOST:PORT`` of an existing Dask scheduler.
        force: redo the jobs whose records match.
        retries: reruns of a job whose worker died (and of a task that raised).
        quiet: no progress bar.
        console: a rich Console for the bar and the dashboard line (default stderr).
        command_line: the commands the jobs run (``CommandLine``).

    Returns:
        BatchResult (the summary CSV is written into the common folder of the jobs).
    """
    from rich.console import Console

    console = console or Console(stderr=True)
    job_list = load_jobs(jobs, out) if not isinstance(jobs, list) else jobs
    version = surfels_version()
    records: list[dict | None] = [None] * len(job_list)
    todo = []
    for k, job in enumerate(job_list):
        clean_work(job.folder)
        key, old = prepare(job, version, command_line)
        if old is not None and not force:
            records[k] = dict(old, status="skipped", previous=old["status"])
        else:
            todo.append((k, job, key))
    link = None
    if todo:
        with client(workers, scheduler, retries) as c:
            link = dashboard(c)
            if link and not quiet:
                console.print(f"Dask dashboard: {link}")
            shares = numba_shares(c)
            futures = {c.submit(_task, job, key, version, shares, command_line,
                                key=f"surfels-{job.name}-"
                                f"{key[:12]}-{time.monotonic_ns()}", retries=retries,
                                pure=False): k for k, job, key in todo}
            _wait(c, futures, records, job_list, len(job_list) - len(todo), quiet, console)
    for job in job_list:
        clean_work(job.folder)
    summary = _write_summary(job_list, records)
    return BatchResult(records, result_rows(job_list, records), summary, link)


def _wait(c, futures: dict, records: list, jobs: list[Job], skipped: int, quiet: bool,
          console) -> None:
    """Collect the futures' records, drawing one bar: done, failed, running."""
    from distributed import wait
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, \
        TimeElapsedColumn

    pending = set(futures)
    keys = {f.key for f in futures}
    with Progress(TextColumn("batch"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[info]}"), TimeElapsedColumn(), console=console,
                  disable=quiet, transient=False) as bar:
        task = bar.add_task("batch", total=len(jobs), completed=skipped, info="")
        while pending:
            try:
                finished, pending = wait(list(pending), timeout=0.5,
                                         return_when="FIRST_COMPLETED")
            except TimeoutError:
                finished = set()
            for f in finished:
                k = futures[f]
                records[k] = _outcome(f, jobs[k])
            running = _running(c, keys)
            done = sum(r is not None and r["status"] in DONE for r in records)
            failed = sum(r is not None and r["status"] == "failed" for r in records)
            bar.update(task, completed=skipped + done + failed,
                       info=f"done {done}, failed {failed}, running {running}, "
                            f"skipped {skipped}")
            pending = set(pending)


def _running(c, keys: set) -> int:
    """How many of ``keys`` run now: those the scheduler gave to a worker, at most as many
    per worker as it has threads (it hands a worker a little more than it can run)."""
    threads = c.nthreads()
    return sum(min(sum(k in keys for k in ks), threads.get(w, 1))
               for w, ks in c.processing().items())


def _outcome(future, job: Job) -> dict:
    """A finished future's record; a task that died (worker lost too often, an error
    outside the command) becomes a failed record, written into the job's folder."""
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - the batch goes on; the record says why
        error = one_line(f"error: {type(exc).__name__}: {exc}")
        record = {"name": job.name, "kind": job.kind, "args": job.args, "status": "failed",
                  "exit_code": 1, "error": error,
                  "figures": {}, "seconds": None}
        job.folder.mkdir(parents=True, exist_ok=True)
        with atomic_path(job.folder / "record.json") as tmp:
            tmp.write_text(json.dumps(record, indent=2) + "\n")
        return record


def _common_folder(jobs: list[Job]) -> Path:
    import os

    return Path(os.path.commonpath([str(j.folder.parent) for j in jobs]))


def _row(job: Job, r: dict) -> dict:
    """A job's summary row (the CSV's fields)."""
    figs = ", ".join(f"{k} {v}" for k, v in (r.get("figures") or {}).items())
    return {"name": job.name, "kind": job.kind, "status": r["status"],
            "seconds": "" if r.get("seconds") is None else f"{r['seconds']:.2f}",
            "figures": figs, "error": r.get("error") or "", "folder": str(job.folder)}


def _write_summary(jobs: list[Job], records: list[dict]) -> Path:
    path = _common_folder(jobs) / SUMMARY
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_FIELDS)
    w.writeheader()
    w.writerows(result_rows(jobs, records))
    with atomic_path(path) as tmp:
        tmp.write_text(buf.getvalue())
    return path


def result_rows(jobs: list[Job], records: list[dict]) -> list[dict]:
    """The summary rows, one per job."""
    return [_row(job, r) for job, r in zip(jobs, records)]


def summary_table(result: BatchResult):
    """A rich Table of the result: per job, status, seconds, figures, error."""
    from rich.table import Table

    table = Table(title=f"surfels batch: {result.count('done')} done, "
                        f"{result.count('not converged')} not converged, {result.failed} "
                        f"failed, {result.count('skipped')} skipped")
    for col in ("name", "kind", "status", "seconds", "figures", "error"):
        table.add_column(col, overflow="fold")
    for row in result.rows:
        table.add_row(*(row[col] for col in ("name", "kind", "status", "seconds", "figures",
                                             "error")))
    return table
