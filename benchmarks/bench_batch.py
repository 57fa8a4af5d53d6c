"""Parallel rendering benchmark (issue 19): the frames of a morph rendered to an MP4 by
``render_parallel`` on a LocalCluster of 1 worker and of 2 workers, in the same run,
next to the serial ``render_animation``; the ratio, and the time per frame so that a
cluster can be sized (frames x seconds per frame / workers).

    python benchmarks/bench_batch.py                    # 200 frames, 800x600
    python benchmarks/bench_batch.py --frames 40 --size 400x300 --workers 1 2 4

The frames are made once (the README sphere -> torus morph, ~2,200 particles, a frame
every 2 iterations)
into --cache and reused. Each cluster renders a few frames first (its workers load
numba's compiled kernels), then the timed MP4; cluster start-up is timed apart.
"""

from __future__ import annotations

import argparse
import glob
import os
import time
from pathlib import Path


def make_frames(folder: Path, n: int, source: str, destination: str) -> list[str]:
    """``n`` frames of a morph in ``folder`` (kept when already there)."""
    from surfels.morph import Morph
    from surfels.morph.specs import parse_shape
    from surfels.io import save

    have = sorted(glob.glob(str(folder / "frame_*.ply")))
    if len(have) >= n:
        return have[:n]
    folder.mkdir(parents=True, exist_ok=True)
    src, dst = parse_shape(source)[0], parse_shape(destination)[0]
    src.scale = dst.scale
    m = Morph(src, dst, epsilon=0.03, eps_max=0.3)
    out = []
    for k in range(n):
        f = folder / f"frame_{k:04d}.ply"
        save(m.frame(), f)
        out.append(str(f))
        m.step(2)
    return out


def _cpu() -> float:
    """CPU seconds of this process and its finished children (ffmpeg)."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--size", default="800x600")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--source", default="sphere:radius=21.3")
    ap.add_argument("--destination", default="torus:major=18,minor=8")
    ap.add_argument("--cache", default="/tmp/surfels_bench_batch_frames_2k")
    ap.add_argument("--out", default="/tmp/surfels_bench_batch.mp4")
    args = ap.parse_args()

    import distributed

    import surfels  # noqa: F401  (numba's threading defaults)
    from surfels.batch.frames import render_parallel
    from surfels.render.animate import render_animation
    from surfels.render.frame import parse_size

    size = parse_size(args.size)
    t0 = time.perf_counter()
    files = make_frames(Path(args.cache), args.frames, args.source, args.destination)
    n_particles = surfels.load(files[-1]).n
    print(f"{len(files)} frames ({surfels.load(files[0]).n} -> {n_particles} particles, "
          f"{args.source} -> {args.destination}) ready in {time.perf_counter() - t0:.1f} s; "
          f"{size[0]}x{size[1]}, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.2f}")
    render_animation(files[:3], args.out, size=size)           # warm this process
    t, mine = time.perf_counter(), _cpu()
    render_animation(files, args.out, size=size)
    serial = time.perf_counter() - t
    print(f"serial render_animation: {serial:.2f} s, {serial / len(files) * 1000:.1f} ms/frame, "
          f"CPU {(_cpu() - mine) / len(files) * 1000:.1f} ms/frame (with ffmpeg)")
    rows = []
    for w in args.workers:
        t = time.perf_counter()
        with distributed.LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                                      dashboard_address=None, silence_logs=50,
                                      env={"NUMBA_NUM_THREADS": str(max(1, (os.cpu_count() or 1)
                                                                        // w))}) as cl, \
                distributed.Client(cl) as c:
            start = time.perf_counter() - t
            render_parallel(c, files[: 2 * w], args.out, size=size)  # warm every worker
            before, mine = c.run(_cpu), _cpu()
            t = time.perf_counter()
            render_parallel(c, files, args.out, size=size)
            wall = time.perf_counter() - t
            worker_cpu = sum(c.run(_cpu).values()) - sum(before.values())
            client_cpu = _cpu() - mine
        rows.append((w, start, wall))
        print(f"{w} worker(s): start-up {start:.1f} s, render {wall:.2f} s, "
              f"{wall / len(files) * 1000:.1f} ms/frame, {len(files) / wall:.1f} frames/s; "
              f"CPU per frame: workers {worker_cpu / len(files) * 1000:.1f} ms, client "
              f"(gather + ffmpeg) {client_cpu / len(files) * 1000:.1f} ms", flush=True)
    base = rows[0][2]
    print("\n| workers | render s | ms / frame | speed-up vs 1 worker |\n|---|---|---|---|")
    for w, _, wall in rows:
        print(f"| {w} | {wall:.2f} | {wall / len(files) * 1000:.1f} | {base / wall:.2f} |")
    print(f"| serial (in-process) | {serial:.2f} | {serial / len(files) * 1000:.1f} | "
          f"{base / serial:.2f} |")


if __name__ == "__main__":
    main()
