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
"""

from __future__ import annotations

import json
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

    Session(stdout=io.StringIO()).run_string(script(600))  # imports, grammar
    text = script(lines)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    session = Session(stdout=io.StringIO())
    t, c = time.perf_counter(), time.process_time()
    session.run_string(text)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"lines": lines, "s": wall, "cpu_s": cpu, "peak_mb": peak / 1024,
                      "grown_mb": (peak - base) / 1024,
                      "particles": sum(s.n for s in session.systems.values())}))


def run(lines: int) -> dict:
    """One size in a fresh process: {lines, s, cpu_s, peak_mb, grown_mb, particles}."""
    out = subprocess.run([sys.executable, __file__, "--child", str(lines)], check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        _child(int(sys.argv[2]))
        sys.exit(0)
    sizes = [int(a) for a in sys.argv[1:]] or [20_000, 50_000, 100_000, 200_000]
    print(f"{'lines':>8} {'seconds':>8} {'CPU s':>8} {'us/line':>8} {'peak MB':>8} {'grown MB':>8} "
          f"{'particles':>9}")
    for n in sizes:
        r = run(n)
        print(f"{r['lines']:>8,} {r['s']:>8.2f} {r['cpu_s']:>8.2f} {1e6 * r['s'] / n:>8.1f} {r['peak_mb']:>8.1f} "
              f"{r['grown_mb']:>8.1f} {r['particles']:>9,}", flush=True)
