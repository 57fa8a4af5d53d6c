"""``surfels morph SRC DST``: morph one particle system into another (thesis §4)."""

from __future__ import annotations

import math
import sys
import time
from enum import Enum
from pathlib import Path

import typer

from .main import EXIT_NOT_CONVERGED, app


class Macro(str, Enum):
    eigen = "eigen"
    rigid = "rigid"
    none = "none"


class Map(str, Enum):
    auto = "auto"
    wedge = "wedge"
    nearest = "nearest"
    spherical = "spherical"


def estimated_total(residuals, tolerance: float, done: int, cap: int, window: int = 50) -> int:
    """Iterations a morph will likely take, from the decay of its mean residual.

    The residual falls about exponentially while pairs close a fraction eps of their gap
    per iteration: the rate over the last ``window`` iterations extrapolates when it
    reaches ``tolerance``. No decay (or too short a record): ``cap``.

    Args:
        residuals: the mean pair residual of every iteration so far.
        tolerance: the residual of convergence (same units).
        done: iterations done.
        cap: --max-iterations.
    """
    if len(residuals) < 2:
        return cap
    w = min(window, len(residuals) - 1)
    now, before = float(residuals[-1]), float(residuals[-1 - w])
    if not (now > 0 and before > now and math.isfinite(before)):
        return cap if now > tolerance else done
    rate = math.log(before / now) / w
    left = math.log(now / tolerance) / rate if now > tolerance else 0.0
    return int(min(cap, max(done, done + math.ceil(left))))


def time_left(done: int, total: int, cap: int, elapsed: float) -> float | None:
    """Seconds a morph likely has left: ``total`` (``estimated_total``) less the
    iterations done, at the mean pace so far; None while there is no estimate (the
    residual is not falling, so ``total`` is the cap) or nothing is done yet."""
    if done <= 0 or total >= cap or elapsed <= 0:
        return None
    return max(0.0, (total - done) * elapsed / done)


def _shape(parse_shape, spec: str, what: str):
    """The particle system of a spec; numbers that overflow the shape generators are the
    spec's fault (``sphere:radius=1e308``), said in one line."""
    from ..errors import SurfelsError

    try:
        return parse_shape(spec)[0]
    except (OverflowError, ValueError) as exc:
        if isinstance(exc, SurfelsError):
            raise
        raise SurfelsError(f"{what} {spec!r}: a number is out of range for the shape "
                           f"({type(exc).__name__}: {exc})") from None


@app.command(short_help="Morph one particle system into another; write its frames.")
def morph(
    source: str = typer.Argument(..., metavar="SOURCE",
                                 help="PLY file or shape spec, e.g. sphere:radius=10, "
                                      "torus:major=8,minor=3, plane:nx=10,ny=10, several joined "
                                      "with +"),
    destination: str = typer.Argument(..., metavar="DESTINATION",
                                      help="PLY file or shape spec (as SOURCE)"),
    out: Path = typer.Option(..., "--out", "-o", help="folder for frame_NNNN.ply and final.ply"),
    every: int = typer.Option(10, "--every", "-n", min=1, help="write a frame every N iterations"),
    epsilon: float = typer.Option(0.03, "--epsilon", "-e", min=1e-6, max=1.0,
                                  help="morph force coefficient eps (thesis 4.2.4; the schedule "
                                       "raises it when progress stalls)"),
    max_iterations: int = typer.Option(5000, "--max-iterations", "-m", min=1,
                                       help="stop after this many iterations (exit status 3 "
                                            "if not converged by then)"),
    macro: Macro = typer.Option(Macro.eigen, help="macro alignment"),
    correspondence: Map = typer.Option(Map.auto, help="how source and destination particles are "
                                       "paired (MorphParams.correspondence)"),
    grow: bool = typer.Option(True, "--grow/--no-grow", help="particle birth (thesis 4.2.5)"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
) -> None:
    """Morph SOURCE into DESTINATION, writing OUT/frame_NNNN.ply (frame 0 is the source)
    and OUT/final.ply.

    The morph works in model units (the particle sizes); every frame is written in
    DESTINATION's units (its scale), so final.ply lines up with DESTINATION.

    The last line says whether the morph converged and its residual. A morph stopped by
    --max-iterations before converging keeps its frames and exits with status 3.
    """
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from ..errors import SurfelsError
    from ..morph import Morph
    from ..morph.specs import parse_shape
    from ..system import R11

    src, dst = (_shape(parse_shape, spec, what) for spec, what in
                ((source, "SOURCE"), (destination, "DESTINATION")))
    # The morph works in model units and ends in the destination's shape: its frames are
    # written in the destination's units (final.ply lines up with DESTINATION's file).
    src.scale = dst.scale
    if out.exists() and not out.is_dir():
        raise SurfelsError(f"--out {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    m = Morph(src, dst, epsilon=epsilon, eps_max=max(0.3, epsilon), macro=macro.value,
              correspondence=correspondence.value, birth=grow, max_iterations=max_iterations)
    tolerance = m.params.tolerance_r * R11
    if m.eps < epsilon and not quiet:   # the slow start of a growing or shrinking morph
        why = "growing" if m._growing else "shrinking"
        print(f"note: a {why} morph starts at eps {m.eps:g} and goes on at --epsilon {epsilon:g} "
              f"once it has {'grown' if m._growing else 'shed'} most of the way (README "
              f"'Morphing': MorphParams.{why}_epsilon)", file=sys.stderr)
    with Progress(TextColumn("morph"), BarColumn(), TextColumn("{task.completed}/~{task.total}"),
                  TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                  console=Console(stderr=True), disable=quiet, transient=True) as bar:
        task = bar.add_task("morph", total=max_iterations, info="")
        start = time.perf_counter()

        def progress(k, mm):
            if k % 5 == 0:
                r = mm.record
                res = r.residual_mean
                total = estimated_total(res, tolerance, k, max_iterations)
                left = time_left(k, total, max_iterations, time.perf_counter() - start)
                bar.update(task, completed=k, total=total,
                           info=f"{mm.system.n} particles, eps {mm.eps:.3g}, residual "
                                f"{res[-1] / R11 if res else float('nan'):.2f} r"
                                + ("" if left is None else f", ~{left:.0f} s left"))

        res = m.run(max_iterations=max_iterations, every=every, out_dir=out, callback=progress)
    print(f"{len(res.frames)} frames in {out}/ (final.ply)")
    residual = res.record.residual_mean[-1] / R11 if res.record.residual_mean else float("nan")
    if res.converged:
        print(res.summary())
        return
    print(f"not converged: {res.summary()}; the residual {residual:.3f} r(1,1) is above the "
          f"tolerance {m.params.tolerance_r:g} r(1,1) after --max-iterations {max_iterations} "
          f"(exit status {EXIT_NOT_CONVERGED}; raise --max-iterations or --epsilon)")
    raise typer.Exit(EXIT_NOT_CONVERGED)
