"""Script-runner benchmark: python benchmarks/bench_script.py [LINES ...]

Runs scripts of cheap commands, every line a different one (a particle added with its
normal at a distinct place, PARTICLE NUMBER, FOCUS, PHYSICS, CORRESPOND EPS, INTERPOLATION),
through ``Session.run_string``, each size in a fresh process, and prints the wall time
(parse + run), the process's CPU time over the same span (the wall time on a loaded
host overstates the cost; the CPU time less so), the time per line and the process's
peak resident memory. Every command is
a transaction that could be undone, so the figures show whether undoing costs what a
command changes (linear) or a copy of the session (quadratic). Figures only; nothing here
is a test.

``--repeat N`` (default 3) runs every size N times, the sizes taking turns, and prints
for each size the run with the least CPU time (the least disturbed by other jobs) and
the median CPU time; ``gc s`` is the time the cyclic garbage collector took in that
run (its full collections, ``gen2``). The host's load average is printed before and
after: on a shared host the wall time says more about the other jobs than about this
code.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys


def script(lines: int) -> str:
    """``lines`` cheap commands, all distinct, each O(1) (amortized)."""
    out = []
    for i in range(lines):
        k = i % 6
        x, y = (i % 1000) * 2.0, (i // 1000) * 2.0
        if k == 0:
            out.append(f"PARTICLE {x:g} {y:g} 0 0 0 1 s=1")
        elif k == 1:
            out.append("PARTICLE NUMBER")
        elif k == 2:
            out.append(f"INTERPOLATION {'GROW' if i % 4 else 'STRETCH'} MOPS_{'ON' if i % 3 else 'OFF'}")
        elif k == 3:
            out.append(f"FOCUS {1 + (i // 6) % 2}")
        elif k == 4:
            out.append(f"PHYSICS damping = {1 + (i % 10) / 10:g}")
        else:
            out.append(f"CORRESPOND EPS {0.01 + (i % 50) / 100:g}")
    return "\n".join(out) + "\n"


def _child(lines: int) -> None:
    import io
    import resource
    import time

    from surfels.session import Session

    import gc

    Session(stdout=io.StringIO()).run_string(script(600))  # imports, grammar
    text = script(lines)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    session = Session(stdout=io.StringIO())
    collections = [0.0, 0, 0.0]  # [start, full collections, seconds]

    def watch(phase, info):
        if phase == "start":
            collections[0] = time.process_time()
        else:
            collections[1] += info["generation"] == 2
            collections[2] += time.process_time() - collections[0]

    gc.callbacks.append(watch)
    t, c = time.perf_counter(), time.process_time()
    session.run_string(text)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    gc.callbacks.remove(watch)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"lines": lines, "s": wall, "cpu_s": cpu, "peak_mb": peak / 1024,
                      "grown_mb": (peak - base) / 1024, "gc_s": collections[2],
                      "gen2": collections[1],
                      "particles": sum(s.n for s in session.systems.values())}))


def run(lines: int) -> dict:
    """One size in a fresh process: {lines, s, cpu_s, peak_mb, grown_mb, particles}."""
    out = subprocess.run([sys.executable, __file__, "--child", str(lines)], check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _load() -> str:
    return " / ".join(f"{x:.1f}" for x in os.getloadavg())


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        _child(int(sys.argv[2]))
        sys.exit(0)
    args = sys.argv[1:]
    repeat = 3
    if "--repeat" in args:
        at = args.index("--repeat")
        repeat = int(args[at + 1])
        del args[at:at + 2]
    sizes = [int(a) for a in args] or [20_000, 50_000, 100_000, 200_000]
    print(f"load average (1 / 5 / 15 min) before: {_load()}; {repeat} runs a size", flush=True)
    runs: dict[int, list[dict]] = {n: [] for n in sizes}
    for _ in range(repeat):
        for n in sizes:
            runs[n].append(run(n))
    print(f"{'lines':>8} {'seconds':>8} {'CPU s':>8} {'CPU us/line':>11} {'median CPU':>10} "
          f"{'gc s':>6} {'gen2':>4} {'peak MB':>8} {'grown MB':>8} {'particles':>9}")
    for n in sizes:
        r = min(runs[n], key=lambda x: x["cpu_s"])
        med = statistics.median(x["cpu_s"] for x in runs[n])
        print(f"{r['lines']:>8,} {r['s']:>8.2f} {r['cpu_s']:>8.2f} {1e6 * r['cpu_s'] / n:>11.1f} "
              f"{med:>10.2f} {r['gc_s']:>6.2f} {r['gen2']:>4} {r['peak_mb']:>8.1f} "
              f"{r['grown_mb']:>8.1f} {r['particles']:>9,}", flush=True)
    print(f"load average after: {_load()}")
