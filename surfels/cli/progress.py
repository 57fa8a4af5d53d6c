"""Progress bars of the long commands: rich bars on stderr, one per stage, or nothing
with ``--quiet``."""

from __future__ import annotations

import contextlib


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
