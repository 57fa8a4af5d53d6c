"""Physics benchmark (same as `surfels bench`):

    python benchmarks/bench_physics.py [N ...]
    python benchmarks/bench_physics.py --vs-lammps [N]   # beside LAMMPS' in.lj, same run
    python benchmarks/bench_physics.py --scaling [N] [--mixed]  # 2 / 1 threads beside controls

``--vs-lammps`` runs LAMMPS' standard in.lj (32k atoms, lj/cut 2.5, 200 steps; `lmp` on
PATH, e.g. `apt-get install -y lammps`) and surfels at N particles (default 100,000) on
1 and 2 threads / ranks, interleaved, and prints both in-cutoff pair rates and their
ratio; without LAMMPS it says how to install it and runs the surfels half.
``--scaling`` times the pair kernel, the integration and full steps at N (default
100,000) on 1 and 2 threads beside ALU, SIMD and memory-bandwidth controls in the same
rounds: on a shared machine the ALU control's speed-up is the share of the second core
the other tenants leave; ``--mixed`` times the mixed-precision kernel and steps.
"""

import sys

from surfels.bench import (print_scaling, run_physics_benchmark, run_vs_lammps,
                           scaling_with_controls)

if __name__ == "__main__":
    args = sys.argv[1:]
    if "--scaling" in args:
        args.remove("--scaling")
        precision = "double"
        if "--mixed" in args:
            args.remove("--mixed")
            precision = "mixed"
        print_scaling(scaling_with_controls(int(args[0]) if args else 100_000,
                                            precision=precision))
    elif "--vs-lammps" in args:
        args.remove("--vs-lammps")
        run_vs_lammps(int(args[0]) if args else 100_000)
    else:
        sizes = [int(a) for a in args] or [1_000, 10_000, 100_000, 1_000_000]
        run_physics_benchmark(sizes, steps=50, threads=[1, 2])
