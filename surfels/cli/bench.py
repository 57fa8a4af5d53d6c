"""``surfels bench``: the performance suite (benchmarks/)."""

from __future__ import annotations

import typer

from .main import app


def _counts(what: str):
    def parse(text: str):
        try:
            values = [int(x) for x in text.split(",")]
        except ValueError:
            values = []
        if not values or min(values) < 1:
            raise typer.BadParameter(f"{what} must be comma-separated whole numbers >= 1, "
                                     f"got {text!r}")
        return values
    return parse


@app.command(short_help="The physics benchmark: steps/s, pairs/s, neighbor build vs cKDTree.")
def bench(
    sizes: str = typer.Option("1000,10000,100000", callback=_counts("--sizes"),
                              help="comma-separated particle counts"),
    steps: int = typer.Option(50, min=1, help="timed steps per size"),
    threads: str = typer.Option("1,2", callback=_counts("--threads"),
                                help="comma-separated thread counts"),
) -> None:
    """Steps/s and pair interactions/s of Simulation.step, and neighbor build vs cKDTree."""
    from ..bench import run_physics_benchmark

    run_physics_benchmark(sizes, steps, threads)
