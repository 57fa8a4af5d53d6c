"""Physics benchmark: python benchmarks/bench_physics.py [N ...]  (same as `surfels bench`)."""

import sys

from surfels.bench import run_physics_benchmark

if __name__ == "__main__":
    sizes = [int(a) for a in sys.argv[1:]] or [1_000, 10_000, 100_000, 1_000_000]
    run_physics_benchmark(sizes, steps=50, threads=[1, 2])
