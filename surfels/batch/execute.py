"""One batch job, run where Dask puts it: the CLI command in-process, its outputs in a
working folder renamed onto the job's folder only when the job is over.

The working folder sits beside the job's folder, named
``.NAME.batch-HOST-PID-XXXXXX`` (the host and process that write it), so a worker killed
mid-job leaves only a hidden folder that the batch removes (``clean_work``) and never a
half-written job folder. Every job folder holds ``record.json`` (``RECORD``): status,
exit code, one-line error, inputs, parameters, surfels version, headline figures,
outputs and seconds.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shlex
import shutil
import socket
import time
import uuid
from pathlib import Path

from .jobs import CommandLine, Job, bind_outputs, input_files, job_key, parse_args

RECORD = "record.json"
"""The name of a job's record in its folder."""
WORK_TAG = ".batch-"
"""What names a job's working folder: ``.NAME`` + WORK_TAG + ``HOST-PID-XXXXXX``."""
DONE = ("done", "not converged")
"""Statuses of jobs whose outputs were committed (a re-run skips them)."""
_FIGURE = re.compile(r"(?<![\w.(])(?<!< )(\d[\d,]*(?:\.\d+)?) (particles|frames|vertices|faces|"
                     r"iterations|born|removed|triangles|pairs)\b")
"""A count and its word; not one in parentheses or after "< " (the mesh report's line
"of < 50 faces  0 (0 faces)" had overwritten the mesh's own face count)."""
_RESIDUAL = re.compile(r"residual (\d+(?:\.\d+)?(?:e[-+]?\d+)?) r")


def surfels_version() -> str:
    """The installed surfels version (the package's own when not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("surfels")
    except PackageNotFoundError:  # pragma: no cover - a bare source tree
        from .. import __version__

        return __version__


def read_record(folder: Path) -> dict | None:
    """The record of a job folder, or None (no folder, no record, unreadable)."""
    try:
        return json.loads((Path(folder) / RECORD).read_text())
    except (OSError, ValueError):
        return None


def headline(stdout: str) -> dict:
    """Headline figures from what a command printed: counts (particles, frames,
    vertices, faces, iterations, born, removed, triangles, pairs; the last one printed
    of each), the morph's residual in r(1,1) and whether it converged."""
    figures: dict = {}
    for value, word in _FIGURE.findall(stdout):
        v = float(value.replace(",", ""))
        figures[word] = int(v) if v.is_integer() else v
    res = _RESIDUAL.findall(stdout)
    if res:
        figures["residual_r"] = float(res[-1])
    if re.search(r"\b(converged|stopped|settled \(.*?\)) after \d+ iterations", stdout):
        figures["converged"] = bool(re.search(r"(?<!not )\bconverged after|\bsettled \(",
                                              stdout))
    return figures


def _work_folder(folder: Path) -> Path:
    host = re.sub(r"[^A-Za-z0-9]", "", socket.gethostname())[:32] or "host"
    work = folder.parent / f".{folder.name}{WORK_TAG}{host}-{os.getpid()}-{uuid.uuid4().hex[:6]}"
    work.mkdir(parents=True)
    return work


def clean_work(folder: Path) -> list[Path]:
    """Remove the working folders of ``folder``'s job left by killed attempts (call when
    no attempt of the job is running); return what went."""
    folder = Path(folder)
    gone = []
    with contextlib.suppress(OSError):
        for entry in folder.parent.iterdir():
            if entry.name.startswith(f".{folder.name}{WORK_TAG}") and entry.is_dir():
                shutil.rmtree(entry, ignore_errors=True)
                gone.append(entry)
    return gone


def _commit(work: Path, folder: Path) -> None:
    """Rename the finished working folder onto the job's folder (an older one goes)."""
    old = None
    if folder.exists():
        old = folder.parent / f".{folder.name}.old-{os.getpid()}-{uuid.uuid4().hex[:6]}"
        os.rename(folder, old)
    os.rename(work, folder)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _pin_numba(threads: int | None) -> int:
    """Limit numba's parallel loops of this thread to ``threads`` (its share of cores)."""
    import numba

    if threads:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    return numba.get_num_threads()


def _invoke(job: Job, work: Path, links: list[Path],
            command_line: CommandLine) -> tuple[int, str, str]:
    """Run the job's command as ``surfels KIND ARGS`` would, writing into ``work``.

    Returns:
        (exit status, stdout, stderr) with the command line's one-line error in stderr.
    """
    import typer

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            cmd, ctx = parse_args(job, command_line)
            bind_outputs(job, ctx, work)
            if job.kind == "run":
                script = Path(ctx.params["script"])
                if script.is_file():
                    ctx.params["script"] = shutil.copy2(script, work / script.name)
                for f in input_files(job, ctx)[1:]:
                    link = work / f.name
                    if not link.exists():
                        link.symlink_to(f)
                        links.append(link)
            with ctx:
                cmd.invoke(ctx)
            code = 0
        except typer.Exit as exc:
            code = exc.exit_code
        except BaseException as exc:  # noqa: BLE001 - every failure is the job's one line
            if isinstance(exc, SystemExit):
                code = exc.code if isinstance(exc.code, int) else 1
            else:
                code = command_line.error_code(exc)
    return code, out.getvalue(), err.getvalue()


def run_job(job: Job, key: str, version: str, threads: int | None = None, *,
            command_line: CommandLine) -> dict:
    """Run one job and commit its folder; return its record (also in ``folder/RECORD``).

    Args:
        job: the job.
        command_line: the commands the job's kind names (``CommandLine``).
        key: its ``job_key`` (stored in the record; a re-run with the same key skips it).
        version: the surfels version of the batch (recorded).
        threads: numba threads for this job (the worker's share of its host's cores).

    Returns:
        The record: a failed job has ``status`` "failed" and its one-line ``error``, and
        its folder holds only the record (partial outputs are dropped).
    """
    t0 = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    numba_threads = _pin_numba(threads)
    work = _work_folder(job.folder)
    links: list[Path] = []
    try:
        if job.error is not None:
            code, stdout, stderr = 1, "", f"error: job {job.name}: {job.error}"
        else:
            code, stdout, stderr = _invoke(job, work, links, command_line)
    finally:
        for link in links:
            with contextlib.suppress(OSError):
                link.unlink()
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    files, parameters = _parsed(job, command_line)
    status = ("done" if code == 0 else "not converged" if code == command_line.not_converged
              else "failed")
    if status == "failed":
        for entry in work.iterdir():  # partial outputs go: the folder says only why
            shutil.rmtree(entry) if entry.is_dir() and not entry.is_symlink() else entry.unlink()
    error = None
    if status == "failed":
        error = lines[-1] if lines else f"exit status {code}"
    elif status == "not converged":
        error = [ln for ln in stdout.splitlines() if ln.strip()][-1]
    outputs = sorted((str(p.relative_to(work)), p.stat().st_size)
                     for p in work.rglob("*") if p.is_file())
    record = {
        "name": job.name, "kind": job.kind, "args": job.args, "inputs": job.inputs,
        "command": shlex.join(["surfels", job.kind, *job.args]), "key": key,
        "surfels": version, "status": status, "exit_code": code, "error": error,
        "figures": headline(stdout) if status != "failed" else {},
        "outputs": [{"path": p, "bytes": b} for p, b in outputs],
        "input_files": [str(f) for f in files], "parameters": parameters,
        "stdout": stdout[-4000:], "host": socket.gethostname(), "pid": os.getpid(),
        "numba_threads": numba_threads, "started": started,
        "seconds": round(time.perf_counter() - t0, 3),
    }
    (work / RECORD).write_text(json.dumps(record, indent=2) + "\n")
    _commit(work, job.folder)
    return record


def _parsed(job: Job, command_line: CommandLine) -> tuple[list[Path], dict]:
    """The job's input files and its command's parameters, defaults included (JSON
    values); nothing when its arguments do not parse (its own error says why)."""
    if job.error is not None:
        return [], {}
    try:
        _, ctx = parse_args(job, command_line)
    except Exception:  # noqa: BLE001 - the job's own error says why
        return [], {}
    return input_files(job, ctx), {k: _json(v) for k, v in sorted(ctx.params.items())}


def _json(value):
    """A parsed CLI value as JSON: numbers, flags and None as they are, enums by value,
    tuples as lists, paths as text."""
    from enum import Enum

    if value is None or isinstance(value, (bool, int, float)):
        return value
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, (list, tuple)):
        return [_json(v) for v in value]
    return str(value)


def prepare(job: Job, version: str, command_line: CommandLine) -> tuple[str, dict | None]:
    """The job's key and, when its folder holds a committed record with that key, the
    record (the job is then skipped)."""
    key = job_key(job, _parsed(job, command_line)[0], version)
    record = read_record(job.folder)
    if record is not None and record.get("key") == key and record.get("status") in DONE:
        return key, record
    return key, None
