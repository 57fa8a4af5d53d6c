"""Progress bars of the long commands: rich bars on stderr, one per stage, or nothing
with ``--quiet``. A bar also shows how many particle-steps the physics' guard against
catapults held back while it ran (``surfels.physics.simulation.limited_total``), when
that is not zero: a squeezed start (overlapping particles, a dense sample) shows there."""

from __future__ import annotations

import contextlib


def limiter_note(held: int) -> str:
    """The bar's note for ``held`` particle-steps held back by the guard ('' for 0)."""
    if held <= 0:
        return ""
    return f"limiter: {held:,} particle-step{'s' if held != 1 else ''} held back"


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

    from ..physics.simulation import limited_total

    with Progress(TextColumn("{task.description:<24}"), BarColumn(),
                  TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                  TextColumn("{task.fields[note]}"),
                  console=Console(stderr=True), transient=transient) as bar:
        tasks: dict = {}
        base: dict = {}

        def update(key, description: str, done: int, total: int) -> None:
            if key not in tasks:
                tasks[key] = bar.add_task(description, total=total, note="")
                base[key] = limited_total()
            bar.update(tasks[key], completed=done, total=total,
                       note=limiter_note(limited_total() - base[key]))

        yield update


def command_bars(console):
    """A progress factory for ``Session`` (``surfels run``): one rich bar per long command
    (ANIMATE, ...), with the guard's note (``limiter_note``) of the particle-steps held
    back during the command.

    Args:
        console: the rich Console to draw on (stderr).

    Returns:
        ``factory(description, total)``, a context manager yielding an object with
        ``update(done)``.
    """
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)

    from ..physics.simulation import limited_total

    @contextlib.contextmanager
    def factory(description: str, total: int):
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), TimeRemainingColumn(),
                      TextColumn("{task.fields[note]}"), console=console,
                      transient=True) as progress:
            task = progress.add_task(description, total=total, note="")
            base = limited_total()

            class _Bar:
                def update(self, done: int) -> None:
                    progress.update(task, completed=done,
                                    note=limiter_note(limited_total() - base))

            yield _Bar()

    return factory
