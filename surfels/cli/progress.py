"""Progress bars of the long commands: rich bars on stderr, one per stage, or nothing
with ``--quiet``."""

from __future__ import annotations

import contextlib
from typing import Callable


@contextlib.contextmanager
def stage_bars(quiet: bool, transient: bool = True):
    """Yield ``update(key, description, done, total)``: one bar per key, on stderr.

    Args:
        quiet: yield an update that draws nothing.
        transient: remove the bars when the block ends.
    """
    if quiet:
        yield lambda key, description, done, total: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("{task.description:<24}"), BarColumn(),
                  TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                  console=Console(stderr=True), transient=transient) as bar:
        tasks: dict = {}

        def update(key, description: str, done: int, total: int) -> None:
            if key not in tasks:
                tasks[key] = bar.add_task(description, total=total)
            bar.update(tasks[key], completed=done, total=total)

        yield update


def command_bars(console, limited: Callable[[], int] | None = None):
    """A progress factory for ``Session``: one rich bar per long command (ANIMATE, ...).

    Args:
        console: the rich Console to draw on (stderr).
        limited: returns how many particle-steps the displacement limiter has held back
            so far (``Simulation.limited_total`` summed); while a command runs, the bar
            shows how many it added, when that is not zero.

    Returns:
        ``factory(description, total)``, a context manager yielding an object with
        ``update(done)``.
    """
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)

    @contextlib.contextmanager
    def factory(description: str, total: int):
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), TimeRemainingColumn(), TextColumn("{task.fields[note]}"),
                      console=console, transient=True) as progress:
            task = progress.add_task(description, total=total, note="")
            base = limited() if limited else 0

            class _Bar:
                def update(self, done: int) -> None:
                    held = limited() - base if limited else 0
                    note = f"limiter: {held:,} particle-steps held back" if held > 0 else ""
                    progress.update(task, completed=done, note=note)

            yield _Bar()

    return factory
