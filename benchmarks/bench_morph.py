"""Morph benchmark: the six primitive morphs of thesis §4.4, measured against the
analytic destination surface (issue 6 acceptance). Prints a Markdown table.

    NUMBA_NUM_THREADS=1 python benchmarks/bench_morph.py            # README sizes (>= 2000)
    NUMBA_NUM_THREADS=1 python benchmarks/bench_morph.py --scale 0.5
    NUMBA_NUM_THREADS=2 python benchmarks/bench_morph.py --perturb 1e-12  # robustness
    python benchmarks/bench_morph.py --real                          # real shapes (>= 8k)
    python benchmarks/bench_morph.py --real --real-scale 0.3 --only 1
    python benchmarks/bench_morph.py --real --only 4 --perturb 1e-12 --seed 2  # one run of a row's spread
    python benchmarks/bench_morph.py --untuned --real-scale 0.5      # pairs not tuned on
    python benchmarks/bench_morph.py --untuned --set stall_ratio=0.95  # a MorphParams variant

Columns: destination particles, iterations, wall seconds, final mean / max distance to
the analytic surface and the largest hole (all in r(1,1)), count error, components
(final / destination), frames checked, worst sparse fraction outside rip frames, largest
single-iteration move (r(1,1)), whether the component count was monotone and never 0,
milliseconds per morph iteration (the frames' measurements excluded; CPU time of the
process, ``--clock wall`` for wall time) and that over the seconds of one plain physics step (the mean of one on the source and one on the final
system: same particle counts and physics, same process; issue 15's ratio).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from surfels.morph import Morph
from surfels.morph.metrics import component_count, flipped_fraction, sparse_fraction, surface_report
from surfels.morph.specs import parse_shape, primitive_cases as cases
from surfels.system import R11

CLOCK = time.process_time
"""The clock of the ms / iteration and physics-step columns: CPU time of this process
(``--clock wall``: ``time.perf_counter``), so that other processes on a shared host
inflate the ratio less; the wall s column is wall time."""


def physics_step_seconds(system, params, steps: int = 50, windows: int = 3) -> float:
    """Median seconds of one plain ``Simulation.step`` on a copy of ``system`` (the same
    particle count and physics as the morph's, in the same process: the reference of the
    morph-iteration / physics-step ratio of issue 15)."""
    from surfels.physics.simulation import Simulation

    sim = Simulation(system.copy(), params)
    sim.step(5)
    times = []
    for _ in range(windows):
        t = CLOCK()
        sim.step(steps)
        times.append((CLOCK() - t) / steps)
    return float(np.median(times))


def reference_step(source, morph) -> float:
    """The physics step a morph iteration is compared with: the mean of one step on the
    source and one on the morph's final system (a growing or shrinking morph's count
    runs between the two)."""
    prm = morph.simulation.params
    return 0.5 * (physics_step_seconds(source, prm) + physics_step_seconds(morph.system, prm))


#: The seed of ``--perturb`` unless ``--seed`` names another.
PERTURB_SEED = 12345


def perturbed(system, perturb: float, seed: int = PERTURB_SEED):
    """``system`` with every position moved by a seeded uniform offset of up to
    ``perturb`` per coordinate (round-off-level changes, like another thread count, must
    not change whether the figures hold); itself when ``perturb`` is 0."""
    if perturb <= 0:
        return system
    out = system.copy()
    out.positions = out.positions + perturb * np.random.default_rng(seed).uniform(
        -1.0, 1.0, out.positions.shape)
    return out


def run_case(src_spec: str, dst_spec: str, every: int = 10, max_iterations: int = 4000,
             perturb: float = 0.0, seed: int = PERTURB_SEED, **overrides) -> dict:
    """Run one morph; sample every ``every`` iterations; return the figures.

    ``perturb`` > 0 moves the source (:func:`perturbed`, ``seed``).
    """
    src = perturbed(parse_shape(src_spec)[0], perturb, seed)
    dst, surface = parse_shape(dst_spec)
    t0 = time.perf_counter()
    m = Morph(src, dst, **overrides)
    comps, sparse = [], []
    morph_s = 0.0
    while m.iteration < max_iterations:
        t1 = CLOCK()
        m.step(every)
        morph_s += CLOCK() - t1
        fr = m.frame()
        comps.append(component_count(fr))
        sparse.append(sparse_fraction(fr))
        if m.converged:
            break
    seconds = time.perf_counter() - t0
    final = m.frame()
    rep = surface_report(final, surface, dst.n, component_count(dst))
    rep["flipped"] = flipped_fraction(final, dst)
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
               components_seq=comps, eps_final=m.eps, morph_seconds=morph_s)
    step = reference_step(src, m)
    rep.update(physics_step=step, ratio=morph_s / max(m.iteration, 1) / step)
    return rep


def run_real(src_name: str, dst_name: str, scale: float = 1.0, every: int = 50,
             max_iterations: int = 3000, perturb: float = 0.0, seed: int = PERTURB_SEED,
             **overrides) -> dict:
    """One real-shape morph (``specs.real_cases``), measured frame by frame; ``perturb`` > 0
    moves the source (:func:`perturbed`, ``seed``)."""
    from surfels.morph.metrics import measure_morph
    from surfels.morph.specs import case_shapes

    shapes = case_shapes(src_name, dst_name, scale)
    m = Morph(perturbed(shapes[src_name], perturb, seed), shapes[dst_name], **overrides)
    rep = measure_morph(m, every=every, max_iterations=max_iterations)
    step = reference_step(shapes[src_name], m)
    rep.update(physics_step=step, ratio=rep["morph_seconds"] / max(rep["iterations"], 1) / step)
    return rep


def real_table(results: list[tuple[str, dict]]) -> str:
    head = ("| morph | src → dst particles | iterations | converged | wall s | mean | max | hole | "
            "count err | flipped | worst loose (src / dst) | worst pieces (src / dst) | worst back faces (dst) "
            "| largest jump | path | ms / iteration | iteration / physics step |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for name, r in results:
        rows.append(
            f"| {name} | {r['src_n']} → {r['dst_n']} | {r['iterations']} | "
            f"{'yes' if r['converged'] else 'no'} | {r['seconds']:.0f} | {r['mean']:.3f} | "
            f"{r['max']:.2f} | {r['hole']:.2f} | {100 * r['count_error']:.1f} % | "
            f"{100 * r['flipped']:.2f} % | {100 * r['worst_loose']:.1f} % ({100 * r['src_loose']:.1f} / "
            f"{100 * r['dst_loose']:.1f} %) | {r['worst_pieces']} ({r['src_pieces']} / {r['dst_pieces']}) | "
            f"{100 * r['worst_backface']:.1f} % "
            f"({100 * r['dst_backface']:.1f} %) | {100 * r['jump']:.1f} % | {r['path']:.2f} | "
            f"{1000 * r['morph_seconds'] / max(r['iterations'], 1):.1f} | {r['ratio']:.1f} |")
    return head + "\n" + "\n".join(rows)


def table(results: list[tuple[str, dict]]) -> str:
    head = ("| morph | src → dst particles | iterations | wall s | mean dist | max dist | hole | "
            "count err | flipped | components | sparse frames | max move | monotone | "
            "ms / iteration | iteration / physics step |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for name, r in results:
        rows.append(
            f"| {name} | {r['src_n']} → {r['dst_n']} | {r['iterations']} | {r['seconds']:.0f} | "
            f"{r['mean']:.3f} | {r['max']:.2f} | {r['hole']:.2f} | {100 * r['count_error']:.1f} % | "
            f"{100 * r['flipped']:.2f} % | {r['components']} ({'ok' if r['components_ok'] else 'WRONG'}) | "
            f"{100 * r['sparse_frac_frames']:.0f} % | {r['max_move']:.2f} | "
            f"{'yes' if r['monotone'] and r['never_zero'] else 'no'} | "
            f"{1000 * r['morph_seconds'] / max(r['iterations'], 1):.1f} | {r['ratio']:.1f} |")
    return head + "\n" + "\n".join(rows)


def parse_overrides(items: list[str]) -> dict:
    """``["stall_ratio=0.95", "correspondence=nearest"]`` -> MorphParams overrides, each
    value typed as the field's default is (checked by ``MorphParams`` itself)."""
    from dataclasses import fields

    from surfels.morph.params import MorphParams

    defaults = MorphParams()
    kinds = {f.name: type(getattr(defaults, f.name)) for f in fields(MorphParams)}
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in kinds:
            raise SystemExit(f"--set {item!r}: give FIELD=VALUE with a MorphParams field "
                             f"({', '.join(sorted(kinds))})")
        kind = kinds[key]
        if kind is bool:
            out[key] = value.lower() in ("1", "true", "yes", "on")
        elif kind in (int, float):
            try:
                out[key] = kind(value)
            except ValueError:
                raise SystemExit(f"--set {item!r}: {key} takes a number ({kind.__name__})") from None
        else:
            out[key] = value
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=1.0, help="scale of every shape (1: README)")
    ap.add_argument("--only", default="", help="comma-separated case numbers (1-6)")
    ap.add_argument("--max-iterations", type=int, default=4000)
    ap.add_argument("--perturb", type=float, default=0.0,
                    help="move every source coordinate by up to this much (seeded), e.g. 1e-12")
    ap.add_argument("--seed", type=int, default=PERTURB_SEED,
                    help="seed of --perturb (one run per seed gives a row's run-to-run spread)")
    ap.add_argument("--real", action="store_true", help="the real-shape morphs instead")
    ap.add_argument("--real-scale", type=float, default=1.0,
                    help="particle count of the real shapes relative to the README's (~8-9k)")
    ap.add_argument("--every", type=int, default=50, help="frame spacing of the real morphs")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                    help="clock of the ms / iteration and physics-step columns (primitive rows)")
    ap.add_argument("--untuned", action="store_true",
                    help="the real-shape morphs no default was tuned on (specs.untuned_cases)")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a MorphParams field for every morph (repeatable), e.g. stall_ratio=0.95")
    a = ap.parse_args()
    global CLOCK
    CLOCK = time.process_time if a.clock == "cpu" else time.perf_counter
    overrides = parse_overrides(a.set)
    if a.real or a.untuned:
        from surfels.morph.specs import real_cases, untuned_cases

        rows = untuned_cases() if a.untuned else real_cases()
        chosen = [int(x) for x in a.only.split(",") if x] or list(range(1, len(rows) + 1))
        results = []
        for k, (name, s, d) in enumerate(rows, 1):
            if k not in chosen:
                continue
            r = run_real(s, d, a.real_scale, a.every, min(a.max_iterations, 3000),
                         perturb=a.perturb, seed=a.seed, **overrides)
            results.append((name, r))
            print(name, {key: (round(v, 4) if isinstance(v, float) else v) for key, v in r.items()},
                  flush=True)
        print()
        print(real_table(results))
        return
    chosen = [int(x) for x in a.only.split(",") if x] or list(range(1, 7))
    results = []
    for k, (name, s, d) in enumerate(cases(a.scale), 1):
        if k not in chosen:
            continue
        r = run_case(s, d, max_iterations=a.max_iterations, perturb=a.perturb, seed=a.seed,
                     **overrides)
        results.append((name, r))
        print(f"{name}: {r['iterations']} it, {r['seconds']:.1f} s, mean {r['mean']:.3f} max {r['max']:.2f} "
              f"hole {r['hole']:.2f} count {r['count']}/{r['dst_n']} comps {r['components']} "
              f"seq {np.unique(r['components_seq']).tolist()} sparse {r['sparse_worst']:.3f} "
              f"move {r['max_move']:.2f} eps {r['eps_final']:.3g} flipped {r['flipped']:.4f} conv {r['converged']}", flush=True)
    print()
    print(table(results))


if __name__ == "__main__":
    main()
