"""``surfels run SCRIPT`` (the Appendix A script language) and ``surfels info FILE``."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from . import app


def _rich_progress(console):
    """A progress factory for Session: one rich bar per long command, on stderr."""
    import contextlib

    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)

    @contextlib.contextmanager
    def factory(description: str, total: int):
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), TimeRemainingColumn(), console=console,
                      transient=True) as progress:
            task = progress.add_task(description, total=total)

            class _Bar:
                def update(self, done: int) -> None:
                    progress.update(task, completed=done)

            yield _Bar()

    return factory


@app.command()
def run(
    script: Path = typer.Argument(..., help="script file in the Appendix A language (.surf)"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bars"),
) -> None:
    """Run a script. Relative file names in it resolve against the script's folder.

    Exits 0 on success; on the first error prints FILE:LINE:COL: message and exits 1.
    Output of commands (PARTICLE NUMBER) goes to stdout, progress bars to stderr.
    A script that ran `UI` keeps its web UI serving after its last line, until Ctrl-C
    (unless it ended with QUIT).
    """
    from rich.console import Console

    from ..errors import SurfelsError
    from ..session import Session

    err = Console(stderr=True)
    progress = None if quiet else _rich_progress(err)
    session = Session(stdout=sys.stdout, progress=progress)
    try:
        try:
            session.run_script(script)
        except BaseException:
            _close_ui(session)
            raise
    except SurfelsError as exc:
        print(f"error: {exc}".replace("\n", " "), file=sys.stderr)
        raise typer.Exit(1) from None
    except Exception as exc:  # a bug: say where, in one line, and exit 2
        where = next((n[len("surfels: while running "):] for n in getattr(exc, "__notes__", ())
                      if n.startswith("surfels: while running ")), str(script))
        print(f"error: {where}: internal error {type(exc).__name__}: {exc} "
              "(please report it)".replace("\n", " "), file=sys.stderr)
        raise typer.Exit(2) from None
    ui = session.ui
    if ui is None:
        return
    if session.quit_requested:
        _close_ui(session)
        return
    print(f"surfels run: the script opened the UI: serving {ui.url}  (Ctrl-C stops)",
          file=sys.stderr, flush=True)
    ui.serve_forever()


def _close_ui(session) -> None:
    """Stop the web UI a script started (if any)."""
    ui = session.ui
    if ui is not None:
        session.ui = None
        ui.close()


@app.command()
def info(
    file: Path = typer.Argument(..., help="a particle file (PLY)"),
) -> None:
    """Print the particle count, the size range and the bounding box of a particle file."""
    from ..errors import SurfelsError
    from ..session import reader_for

    try:
        if not file.is_file():
            raise SurfelsError(f"{file}: no such file")
        system = reader_for(file)(file)
    except SurfelsError as exc:
        print(f"error: {exc}".replace("\n", " "), file=sys.stderr)
        raise typer.Exit(1) from None
    print(f"{file}: {system.n} particles")
    if system.n == 0:
        return
    lo, hi = system.positions.min(axis=0), system.positions.max(axis=0)
    print(f"sizes: {system.sizes.min():.6g} .. {system.sizes.max():.6g}"
          f" (mean {system.sizes.mean():.6g})")
    for axis, a, b in zip("xyz", lo, hi):
        print(f"{axis}: {a:.6g} .. {b:.6g}")
    c = system.centroid
    print(f"centroid: {c[0]:.6g} {c[1]:.6g} {c[2]:.6g}")
    if system.scale != 1.0:
        print(f"scale: {system.scale:.6g}")
