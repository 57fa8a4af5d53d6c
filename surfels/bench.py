"""Physics benchmark: steps/s and pair interactions/s of Simulation.step, and the neighbor
build against scipy's cKDTree on the same points (run by ``surfels bench`` and
``benchmarks/bench_physics.py``). Figures only; nothing here is a test."""

from __future__ import annotations

import time

import numpy as np


def _sphere_for(n: int, relax_steps: int = 20):
    """A sphere of about n size-1 particles, generated as ``surfels.sphere`` makes it."""
    from .shapes import rest_spacing, sphere

    a = rest_spacing()
    radius = np.sqrt(n * np.sqrt(3) / 2 * a * a / (4 * np.pi))
    return sphere(radius, relax_steps=relax_steps)


def _time(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def neighbor_build_vs_ckdtree(system, cutoff: float = 3.0) -> dict:
    """Time our half-list build and cKDTree build + query_pairs at the same radius."""
    from scipy.spatial import cKDTree

    from .physics.neighbors import sorted_half_list as half_list
    from .system import R11

    pos, sz = system.positions, system.sizes
    half_list(pos, sz, cutoff, 0.0)  # compile
    ours = _time(lambda: half_list(pos, sz, cutoff, 0.0))
    radius = cutoff * R11 * float(sz.max())
    ref = _time(lambda: cKDTree(pos).query_pairs(radius, output_type="ndarray"), repeat=2)
    return {"ours_s": ours, "ckdtree_s": ref, "speedup": ref / ours}


def step_rate(system, steps: int, presettle: int = 0, repeat: int = 5) -> dict:
    """Steps/s and unique pairs/s of full Simulation steps (forces + integration + lists).

    The sphere settles freely while it is timed, so the neighbor list is rebuilt as often
    as its motion asks for (``rebuilds`` counts them). ``presettle`` untimed steps first
    measure a calmer, already settled surface instead. The same window is timed
    ``repeat`` times from the same start and the fastest counts (as timeit does: on a
    shared machine the slower runs measure the neighbors' load).
    """
    from .physics.neighbors import sorted_half_list
    from .physics.simulation import Simulation

    best = None
    for _ in range(max(1, repeat)):
        sim = Simulation(system.copy())
        sim.step(3 + presettle)  # compile and build (and settle first, untimed)
        builds0 = sim.neighbor_list.builds
        t = time.perf_counter()
        sim.step(steps)
        dt = time.perf_counter() - t
        if best is None or dt < best[0]:
            best = (dt, sim, sim.neighbor_list.builds - builds0)
    dt, sim, rebuilds = best
    pairs_in_list = int(sim.neighbor_list.offsets[-1])
    final = sim.system
    in_cutoff = int(sorted_half_list(final.positions, final.sizes, sim.params.cutoff)[1][-1])
    return {"steps_per_s": steps / dt, "pairs_in_list": pairs_in_list, "pairs": in_cutoff,
            "pairs_per_s": in_cutoff * steps / dt, "rebuilds": rebuilds}


def run_physics_benchmark(sizes, steps: int, threads) -> list[dict]:
    """Print and return the figures for each size and thread count."""
    import numba
    from rich.console import Console
    from rich.table import Table

    console = Console(width=150)
    rows = []
    table = Table(title="surfels physics benchmark (a sphere of N size-1 particles settling from "
                        "generation; settled = after 300 untimed steps; pairs = unique pairs "
                        "within the cutoff, M pairs/s = pairs x steps/s)")
    for col in ("N", "threads", "steps/s", "M pairs/s", "pairs", "rebuilds",
                "settled steps/s", "nbr build ms", "cKDTree ms", "speedup"):
        table.add_column(col, justify="right")
    max_threads = numba.config.NUMBA_NUM_THREADS
    for n in sizes:
        system = _sphere_for(n)
        for th in threads:
            numba.set_num_threads(min(th, max_threads))
            nb = neighbor_build_vs_ckdtree(system)
            k = steps if n <= 200_000 else max(3, steps // 5)
            sr = step_rate(system, k, repeat=5 if n <= 200_000 else 1)
            settled = (step_rate(system, 2 * k, presettle=300, repeat=1)["steps_per_s"]
                       if n <= 200_000 else float("nan"))
            row = {"n": system.n, "threads": th, **sr, "settled_steps_per_s": settled, **nb}
            rows.append(row)
            table.add_row(f"{system.n:,}", str(th), f"{sr['steps_per_s']:.1f}",
                          f"{sr['pairs_per_s'] / 1e6:.1f}", f"{sr['pairs']:,}",
                          str(sr["rebuilds"]), "-" if settled != settled else f"{settled:.1f}",
                          f"{nb['ours_s'] * 1e3:.1f}",
                          f"{nb['ckdtree_s'] * 1e3:.1f}", f"{nb['speedup']:.2f}x")
    numba.set_num_threads(max_threads)
    console.print(table)
    return rows
