"""``surfels bench``: the performance suite (benchmarks/)."""

from __future__ import annotations

import typer

from . import app


@app.command()
def bench(
    sizes: str = typer.Option("1000,10000,100000", help="comma-separated particle counts"),
    steps: int = typer.Option(50, help="timed steps per size"),
    threads: str = typer.Option("1,2", help="comma-separated thread counts"),
) -> None:
    """Steps/s and pair interactions/s of Simulation.step, and neighbor build vs cKDTree."""
    from ..bench import run_physics_benchmark

    run_physics_benchmark([int(s) for s in sizes.split(",")], steps,
                          [int(t) for t in threads.split(",")])
