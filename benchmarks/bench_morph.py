"""Morph benchmark: the six primitive morphs of thesis §4.4, measured against the
analytic destination surface (issue 6 acceptance). Prints a Markdown table.

    NUMBA_NUM_THREADS=1 python benchmarks/bench_morph.py            # README sizes (>= 2000)
    NUMBA_NUM_THREADS=1 python benchmarks/bench_morph.py --scale 0.5
    NUMBA_NUM_THREADS=2 python benchmarks/bench_morph.py --perturb 1e-12  # robustness

Columns: destination particles, iterations, wall seconds, final mean / max distance to
the analytic surface and the largest hole (all in r(1,1)), count error, components
(final / destination), frames checked, worst sparse fraction outside rip frames, largest
single-iteration move (r(1,1)), whether the component count was monotone and never 0.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from surfels.morph import Morph
from surfels.morph.metrics import component_count, sparse_fraction, surface_report
from surfels.morph.specs import parse_shape, primitive_cases as cases
from surfels.system import R11


def run_case(src_spec: str, dst_spec: str, every: int = 10, max_iterations: int = 4000,
             perturb: float = 0.0, **overrides) -> dict:
    """Run one morph; sample every ``every`` iterations; return the figures.

    ``perturb`` > 0 moves every source position by a seeded uniform offset of that size
    per coordinate (round-off-level changes, like another thread count, must not change
    whether the figures hold).
    """
    src, _ = parse_shape(src_spec)
    if perturb > 0:
        rng = np.random.default_rng(12345)
        src.positions = src.positions + perturb * rng.uniform(-1.0, 1.0, src.positions.shape)
    dst, surface = parse_shape(dst_spec)
    t0 = time.perf_counter()
    m = Morph(src, dst, **overrides)
    comps, sparse = [], []
    while m.iteration < max_iterations:
        m.step(every)
        fr = m.frame()
        comps.append(component_count(fr))
        sparse.append(sparse_fraction(fr))
        if m.converged:
            break
    seconds = time.perf_counter() - t0
    final = m.frame()
    rep = surface_report(final, surface, dst.n, component_count(dst))
    comps = np.asarray(comps)
    changes = np.flatnonzero(np.diff(comps) != 0) + 1
    steps = np.sign(np.diff(comps))
    monotone = bool(np.all(steps >= 0) or np.all(steps <= 0))
    # rip frames: the sample where the component count changes and its neighbours
    rip = np.zeros(comps.size, dtype=bool)
    for c in changes:
        rip[max(0, c - 3):c + 4] = True
    sp = np.asarray(sparse)
    rep.update(dst_n=dst.n, src_n=src.n, iterations=m.iteration, seconds=seconds,
               converged=m.converged, frames=int(comps.size),
               sparse_worst=float(sp[~rip].max()) if (~rip).any() else 0.0,
               sparse_frac_frames=float(np.mean(sp[~rip] >= 0.01)) if (~rip).any() else 0.0,
               max_move=float(np.max(m.record.max_move) / R11),
               monotone=monotone, never_zero=bool(comps.min() > 0),
               components_seq=comps, eps_final=m.eps)
    return rep


def table(results: list[tuple[str, dict]]) -> str:
    head = ("| morph | src → dst particles | iterations | wall s | mean dist | max dist | hole | "
            "count err | components | sparse frames | max move | monotone |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for name, r in results:
        rows.append(
            f"| {name} | {r['src_n']} → {r['dst_n']} | {r['iterations']} | {r['seconds']:.0f} | "
            f"{r['mean']:.3f} | {r['max']:.2f} | {r['hole']:.2f} | {100 * r['count_error']:.1f} % | "
            f"{r['components']} ({'ok' if r['components_ok'] else 'WRONG'}) | "
            f"{100 * r['sparse_frac_frames']:.0f} % | {r['max_move']:.2f} | "
            f"{'yes' if r['monotone'] and r['never_zero'] else 'no'} |")
    return head + "\n" + "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=1.0, help="scale of every shape (1: README)")
    ap.add_argument("--only", default="", help="comma-separated case numbers (1-6)")
    ap.add_argument("--max-iterations", type=int, default=4000)
    ap.add_argument("--perturb", type=float, default=0.0,
                    help="move every source coordinate by up to this much (seeded), e.g. 1e-12")
    a = ap.parse_args()
    chosen = [int(x) for x in a.only.split(",") if x] or list(range(1, 7))
    results = []
    for k, (name, s, d) in enumerate(cases(a.scale), 1):
        if k not in chosen:
            continue
        r = run_case(s, d, max_iterations=a.max_iterations, perturb=a.perturb)
        results.append((name, r))
        print(f"{name}: {r['iterations']} it, {r['seconds']:.1f} s, mean {r['mean']:.3f} max {r['max']:.2f} "
              f"hole {r['hole']:.2f} count {r['count']}/{r['dst_n']} comps {r['components']} "
              f"seq {np.unique(r['components_seq']).tolist()} sparse {r['sparse_worst']:.3f} "
              f"move {r['max_move']:.2f} eps {r['eps_final']:.3g} conv {r['converged']}", flush=True)
    print()
    print(table(results))


if __name__ == "__main__":
    main()
