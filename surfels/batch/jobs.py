"""The jobs of ``surfels batch``: read from a TOML or CSV file, each one CLI command.

A job is one of ``sample``, ``morph``, ``mesh``, ``render`` or ``run`` with the arguments
of that ``surfels`` command, and a folder of its own for what it writes:

- input file names (sample/mesh INPUT, morph SOURCE/DESTINATION when they are PLY files,
  render INPUT patterns, run SCRIPT) resolve against the jobs file's folder;
- output names (sample/mesh OUTPUT, morph and render ``--out``) must be relative: they
  land in the job's folder (``OUT/NAME`` by default).

TOML::

    out = "results"                  # optional: the folder of the job folders
    [[job]]
    name = "ball"                    # optional: KIND-N by default
    kind = "sample"
    args = "ball.obj ball.ply --size 0.5"   # shell words, or a list of strings
    out = "somewhere"                # optional: this job's folder (instead of OUT/NAME)
    inputs = ["head.nii"]            # run jobs: files the script reads (see below)

CSV: a header row with ``kind`` and ``args`` columns (``name``, ``out`` and ``inputs``,
space-separated, optional), one job per row.

A ``run`` job runs a copy of SCRIPT inside its folder, so the names the script writes
land there; the files it reads are named in ``inputs`` and are linked beside the copy
while it runs (the links are removed before the folder is committed).
"""

from __future__ import annotations

import csv
import hashlib
import json
import re
import shlex
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import FileFormatError, ValidationError

KINDS = ("sample", "morph", "mesh", "render", "run")
"""The commands a job may run."""
#: Per kind: the parameters naming files the command reads / writes (click names).
INPUT_PARAMS = {"sample": ("input",), "mesh": ("input",), "morph": ("source", "destination"),
                "render": ("inputs",), "run": ("script",)}
OUTPUT_PARAMS = {"sample": ("output",), "mesh": ("output",), "morph": ("out",),
                 "render": ("out",), "run": ()}
#: Options of the CLI commands a job may not use (the batch is the cluster already).
FORBIDDEN = ("--workers", "-w", "--scheduler")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")
_GLOB = re.compile(r"[*?\[]")


@dataclass
class Job:
    """One job of a jobs file.

    Attributes:
        name: unique within the file; names the job's folder by default.
        kind: one of ``KINDS``.
        args: the command's arguments, as written (shell words split).
        folder: the job's folder (absolute): its outputs and ``record.json``.
        base: the folder relative input names resolve against (the jobs file's).
        inputs: extra input files (run jobs), as written.
        error: why the job cannot run (a bad jobs-file entry), or None.
    """

    name: str
    kind: str
    args: list[str]
    folder: Path
    base: Path
    inputs: list[str] = field(default_factory=list)
    error: str | None = None


@dataclass(frozen=True)
class CommandLine:
    """The command line a batch runs its jobs on. The batch imports no CLI module: the
    CLI hands its own in (``surfels.cli.batch.SURFELS``; ``surfels.batch.run_batch``
    passes it), so a test may hand in another.

    Attributes:
        commands: ``() -> {kind: click command}``, the commands of ``KINDS``. A
            module-level function, so the value pickles by reference and a Dask worker
            imports the command line itself.
        error_code: ``exception -> exit status``, printing the one-line error on stderr
            as the command line would (a failed job's record quotes that line).
        not_converged: the exit status of a morph stopped before it converged (its
            job's outputs are committed, status "not converged").
    """

    commands: Callable[[], Mapping[str, Any]]
    error_code: Callable[[BaseException], int]
    not_converged: int


def parse_args(job: Job, command_line: CommandLine):
    """The click context of the job's command with its file names resolved.

    Input names become absolute (against ``job.base``); output names are checked to be
    relative and joined to the job's working folder later (``bind_outputs``).

    Args:
        job: the job.
        command_line: the commands its kind names.

    Returns:
        (command, context).

    Raises:
        click UsageError / BadParameter: the arguments do not parse (as the CLI says);
        ValidationError: an output name is absolute or leaves the job's folder, or a
            forbidden option is used.
    """
    for a in job.args:
        if a.split("=", 1)[0] in FORBIDDEN:
            raise ValidationError(f"job {job.name}: {a.split('=', 1)[0]} is not allowed inside "
                                  "a batch job (the batch runs on the cluster already)")
    cmd = command_line.commands()[job.kind]
    ctx = cmd.make_context(job.kind, list(job.args))
    for name in INPUT_PARAMS[job.kind]:
        value = ctx.params[name]
        if isinstance(value, (list, tuple)):
            ctx.params[name] = [_resolve_input(job, v) for v in value]
        else:
            ctx.params[name] = _resolve_input(job, value)
    for name in OUTPUT_PARAMS[job.kind]:
        out = Path(ctx.params[name])
        if out.is_absolute() or ".." in out.parts:
            raise ValidationError(f"job {job.name}: the output {out} must be a relative name "
                                  "inside the job's folder (outputs go to its own folder)")
    return cmd, ctx


def _resolve_input(job: Job, value):
    """A file name against the jobs file's folder; shape specs (``sphere:radius=3``) stay."""
    text = str(value)
    if job.kind == "morph" and ":" in text and Path(text).suffix.lower() != ".ply":
        return value
    p = Path(text).expanduser()
    resolved = p if p.is_absolute() else job.base / p
    return type(value)(resolved) if isinstance(value, Path) else str(resolved)


def bind_outputs(job: Job, ctx, work: Path) -> None:
    """Point the context's output names into the working folder ``work``."""
    for name in OUTPUT_PARAMS[job.kind]:
        ctx.params[name] = work / Path(ctx.params[name])


def input_files(job: Job, ctx) -> list[Path]:
    """The files the job reads (patterns expanded; shape specs and missing files left out:
    the command itself says what is missing)."""
    import glob

    names = []
    for name in INPUT_PARAMS[job.kind]:
        value = ctx.params[name]
        names += list(value) if isinstance(value, (list, tuple)) else [value]
    names += [str(_resolve_input(job, i)) for i in job.inputs]
    files: list[Path] = []
    for n in map(str, names):
        if _GLOB.search(n) and not Path(n).exists():
            files += [Path(h) for h in sorted(glob.glob(n))]
        elif Path(n).is_file():
            files.append(Path(n))
    return files


def job_key(job: Job, files: list[Path], version: str) -> str:
    """SHA-256 of what the job's result depends on: kind, arguments, the surfels version
    and each input file's path, size and modification time (ns)."""
    stats = []
    for f in files:
        st = f.stat()
        stats.append([str(f), st.st_size, st.st_mtime_ns])
    blob = json.dumps([job.kind, job.args, job.inputs, version, stats], sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


# ------------------------------------------------------------------ the jobs file
def load_jobs(path, out: str | Path | None = None) -> list[Job]:
    """Read a jobs file (.toml or .csv).

    Args:
        path: the jobs file.
        out: the folder of the job folders (overrides the file's ``out``; default: the
            jobs file's name without its suffix, beside it).

    Returns:
        The jobs in file order. An entry that cannot become a job (unknown kind, no
        args) is a Job with ``error`` set, so it is reported without stopping the rest.

    Raises:
        FileFormatError: the file is missing, not TOML/CSV, or does not parse.
    """
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"{path}: no such jobs file")
    suffix = path.suffix.lower()
    if suffix == ".toml":
        rows, root = _toml_rows(path)
    elif suffix == ".csv":
        rows, root = _csv_rows(path), None
    else:
        raise FileFormatError(f"{path}: a jobs file is .toml or .csv, got {path.suffix!r}")
    base = path.resolve().parent
    root_dir = Path(out) if out is not None else Path(root) if root else Path(path.stem)
    root_dir = root_dir if root_dir.is_absolute() else base / root_dir
    if not rows:
        raise FileFormatError(f"{path}: no jobs (TOML: [[job]] tables; CSV: one row per job)")
    jobs, seen = [], set()
    for k, row in enumerate(rows, 1):
        job = _job(row, k, base, root_dir)
        if job.name in seen:
            raise FileFormatError(f"{path}: job {k}: the name {job.name!r} is used twice")
        seen.add(job.name)
        jobs.append(job)
    return jobs


def _toml_rows(path: Path):
    try:
        import tomllib
    except ImportError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{path}: not valid TOML ({exc})") from None
    rows = data.get("job", [])
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise FileFormatError(f"{path}: jobs are [[job]] tables")
    root = data.get("out")
    if root is not None and not isinstance(root, str):
        raise FileFormatError(f"{path}: out must be a folder name (a string)")
    return rows, root


def _csv_rows(path: Path) -> list[dict]:
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            rows = [{k.strip(): (v or "").strip() for k, v in r.items() if k} for r in reader]
            fields = reader.fieldnames or []
    except (csv.Error, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{path}: not a valid CSV file ({exc})") from None
    if not {"kind", "args"} <= {f.strip() for f in fields}:
        raise FileFormatError(f"{path}: the CSV header must name the columns kind and args "
                              f"(and optionally name, out, inputs), got {fields}")
    for r in rows:
        r["inputs"] = r.get("inputs", "").split()
        for key in ("name", "out"):
            if not r.get(key):
                r.pop(key, None)
    return rows


def _job(row: dict, k: int, base: Path, root: Path) -> Job:
    kind = str(row.get("kind", "")).strip()
    name = str(row.get("name") or f"{kind or 'job'}-{k}")
    args, inputs, error = [], [], None
    raw = row.get("args", "")
    try:
        args = shlex.split(raw) if isinstance(raw, str) else [str(a) for a in raw]
    except ValueError as exc:
        error = f"args do not split into words ({exc})"
    if isinstance(row.get("inputs", []), list):
        inputs = [str(i) for i in row.get("inputs", [])]
    else:
        error = "inputs must be a list of file names"
    if kind not in KINDS:
        error = f"unknown kind {kind!r}: use one of {', '.join(KINDS)}"
    elif not args and error is None:
        error = f"no args: give the arguments of 'surfels {kind}'"
    if not _NAME.match(name):
        error = (f"the name {name!r} must be letters, digits, '-', '_' or '.' (it names the "
                 "job's folder)")
        name = f"job-{k}"
    folder = Path(row["out"]) if row.get("out") else root / name
    folder = folder if folder.is_absolute() else base / folder
    return Job(name, kind, args, folder, base, inputs, error)
