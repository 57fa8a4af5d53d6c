"""Physics benchmark: steps/s and pair interactions/s of Simulation.step, and the neighbor
build against scipy's cKDTree on the same points (run by ``surfels bench`` and
``benchmarks/bench_physics.py``), and beside LAMMPS' standard ``in.lj`` benchmark in the
same run (``benchmarks/bench_physics.py --vs-lammps``). Figures only; nothing here is a
test."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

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


def step_rate(system, steps: int, presettle: int = 0, repeat: int = 5, params=None) -> dict:
    """Steps/s and unique pairs/s of full Simulation steps (forces + integration + lists).

    The sphere settles freely while it is timed, so the neighbor list is rebuilt as often
    as its motion asks for (``rebuilds`` counts them). ``presettle`` untimed steps first
    measure a calmer, already settled surface instead. The same window is timed
    ``repeat`` times from the same start and the fastest counts (as timeit does: on a
    shared machine the slower runs measure the neighbors' load). ``params`` default
    ``Params()``.
    """
    from .physics.neighbors import sorted_half_list
    from .physics.simulation import Simulation

    best = None
    for _ in range(max(1, repeat)):
        sim = Simulation(system.copy(), params)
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


# ----------------------------------------------------------------- beside LAMMPS
LAMMPS_BINARIES = ("lmp", "lmp_serial", "lmp_mpi", "lmp_openmpi", "lmp_mpich")
"""Names the LAMMPS executable goes by (Debian's ``lammps`` package installs ``lmp``)."""
LAMMPS_INSTALL = ("LAMMPS not found (looked for " + ", ".join(LAMMPS_BINARIES) + " on PATH): "
                  "install it with `apt-get install -y lammps` (Debian/Ubuntu; the binary is "
                  "`lmp`, MPI ranks via `mpirun`) or `conda install -c conda-forge lammps`; "
                  "only the surfels half runs")

IN_LJ = """# LAMMPS' standard in.lj benchmark (bench/in.lj): 3d Lennard-Jones melt
variable x index 1
variable y index 1
variable z index 1
variable xx equal 20*$x
variable yy equal 20*$y
variable zz equal 20*$z
units lj
atom_style atomic
lattice fcc 0.8442
region box block 0 ${xx} 0 ${yy} 0 ${zz}
create_box 1 box
create_atoms 1 box
mass 1 1.0
velocity all create 1.44 87287 loop geom
pair_style lj/cut 2.5
pair_coeff 1 1 1.0 1.0 2.5
neighbor 0.3 bin
neigh_modify delay 0 every 20 check no
fix 1 all nve
run {steps}
# not timed: a list with no skin counts the unique pairs within the cutoff
neighbor 0.0 bin
run 0
"""
"""``in.lj`` as LAMMPS ships it (32,000 atoms, lj/cut 2.5, skin 0.3, 200 steps), plus an
untimed ``run 0`` with no skin whose neighbor count is the in-cutoff pairs."""


def find_lammps() -> str | None:
    """The path of the first LAMMPS executable on PATH, or None."""
    for name in LAMMPS_BINARIES:
        path = shutil.which(name)
        if path:
            return path
    return None


def _lammps_packages(lmp: str) -> set[str]:
    """The packages compiled into ``lmp`` (its -h listing)."""
    text = subprocess.run([lmp, "-h"], capture_output=True, text=True, timeout=60).stdout
    m = re.search(r"Installed packages:\s*\n(.*?)\n\s*\n", text, re.S)
    return set(m.group(1).split()) if m else set()


def lammps_command(lmp: str, parallel: int) -> tuple[list[str], str]:
    """The command line running ``lmp`` on ``parallel`` threads or ranks, and how.

    OpenMP threads (``-sf omp``) where the binary has the OPENMP package, else MPI ranks
    through ``mpirun`` (Debian's build has no OPENMP), else None for parallel > 1.
    """
    if parallel == 1:
        return [lmp], "1 rank"
    if "OPENMP" in _lammps_packages(lmp):
        return [lmp, "-sf", "omp", "-pk", "omp", str(parallel)], f"{parallel} OMP threads"
    mpirun = shutil.which("mpirun") or shutil.which("mpiexec")
    if mpirun is None:
        return [], f"no mpirun and no OPENMP package for {parallel}"
    cmd = [mpirun, "-np", str(parallel)]
    if "Open MPI" in subprocess.run([mpirun, "--version"], capture_output=True,
                                    text=True, timeout=30).stdout:
        # unbound ranks: pinned to a core another process holds, a rank waits for it
        cmd += ["--bind-to", "none"] + (["--allow-run-as-root"] if os.geteuid() == 0 else [])
        if parallel > (os.cpu_count() or 1):
            cmd += ["--oversubscribe"]
    return cmd + [lmp], f"{parallel} MPI ranks"


def run_lammps(lmp: str, parallel: int = 1, steps: int = 200) -> dict:
    """Run ``IN_LJ`` once and read LAMMPS' own timing from its log.

    Returns:
        dict with ``how`` (threads or ranks), ``loop_s`` (LAMMPS' loop time of the timed
        run, s), ``atoms``, ``pairs`` (unique pairs within 2.5 sigma at the end),
        ``steps_per_s`` and ``pairs_per_s`` (pairs x steps/s); ``error`` instead where
        the run failed.
    """
    try:
        cmd, how = lammps_command(lmp, parallel)
    except (subprocess.SubprocessError, OSError) as exc:
        return {"how": f"{parallel}", "error": f"LAMMPS did not run: {exc}"}
    if not cmd:
        return {"how": how, "error": how}
    with tempfile.TemporaryDirectory(prefix="surfels_lj_") as tmp:
        Path(tmp, "in.lj").write_text(IN_LJ.replace("{steps}", str(int(steps))))
        try:
            proc = subprocess.run(cmd + ["-in", "in.lj", "-log", "log.lammps", "-screen", "none"],
                                  cwd=tmp, capture_output=True, text=True, timeout=900)
        except (subprocess.SubprocessError, OSError) as exc:
            return {"how": how, "error": f"LAMMPS did not run: {exc}"}
        log_path = Path(tmp, "log.lammps")
        log = log_path.read_text() if log_path.exists() else ""
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms",
                       log)
    neigh = re.findall(r"Total # of neighbors = (\d+)", log)
    if proc.returncode != 0 or len(loops) < 1 or len(neigh) < 2:
        tail = (proc.stderr or proc.stdout or log)[-400:]
        return {"how": how, "error": f"LAMMPS failed (exit {proc.returncode}): {tail}"}
    loop_s, n_steps, atoms = float(loops[0][0]), int(loops[0][1]), int(loops[0][2])
    pairs = int(neigh[-1])
    return {"how": how, "loop_s": loop_s, "atoms": atoms, "pairs": pairs,
            "steps_per_s": n_steps / loop_s, "pairs_per_s": pairs * n_steps / loop_s}


def _load() -> str:
    try:
        return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "load average unknown"


def run_vs_lammps(n: int = 100_000, steps: int = 50, threads=(1, 2), rounds: int = 3,
                  lammps_steps: int = 200, precisions=("double", "mixed")) -> list[dict]:
    """surfels at ``n`` particles beside LAMMPS' in.lj, interleaved in one run.

    Each of ``rounds`` rounds runs, for every thread count t, LAMMPS on t threads/ranks
    and then ``steps`` surfels steps on t threads in each of ``precisions``
    (``Params.precision``; ``step_rate`` with one window), so a busy spell on the shared
    machine slows both alike; the fastest round of each counts. Without LAMMPS
    (``find_lammps``) it says how to install it and runs the surfels half.

    Returns:
        One dict per thread count: ``threads``, ``lammps`` (``run_lammps``'s best, or
        None), and per precision p ``surfels_p`` (``step_rate``'s best) and ``ratio_p``
        (its pair rate / LAMMPS'); ``surfels`` and ``ratio`` are the first precision's.
    """
    import numba
    from rich.console import Console
    from rich.table import Table

    from .params import Params

    console = Console(width=200)
    lmp = find_lammps()
    if lmp is None:
        console.print(LAMMPS_INSTALL)
    max_threads = numba.config.NUMBA_NUM_THREADS
    system = _sphere_for(n)
    best: dict[int, dict] = {t: {"threads": t, "lammps": None,
                                 **{f"surfels_{p}": None for p in precisions}} for t in threads}
    loads = [_load()]
    for _ in range(max(1, rounds)):
        for t in threads:
            if lmp is not None:
                lj = run_lammps(lmp, t, lammps_steps)
                if "error" in lj:
                    console.print(f"LAMMPS on {lj['how']}: {lj['error']}")
                elif best[t]["lammps"] is None or lj["pairs_per_s"] > best[t]["lammps"]["pairs_per_s"]:
                    best[t]["lammps"] = lj
            numba.set_num_threads(min(t, max_threads))
            for p in precisions:
                sr = step_rate(system, steps, repeat=1, params=Params(precision=p))
                key = f"surfels_{p}"
                if best[t][key] is None or sr["pairs_per_s"] > best[t][key]["pairs_per_s"]:
                    best[t][key] = sr
        loads.append(_load())
    numba.set_num_threads(max_threads)
    table = Table(title=f"surfels (sphere of {system.n:,}) beside LAMMPS in.lj (32k atoms, "
                        f"lj/cut 2.5, skin 0.3, {lammps_steps} steps), best of {rounds} "
                        "interleaved rounds; pairs/s = unique in-cutoff pairs x steps/s")
    table.add_column("threads / ranks", justify="right")
    table.add_column("LAMMPS", justify="right")
    table.add_column("LAMMPS steps/s", justify="right")
    table.add_column("LAMMPS M pairs/s", justify="right")
    for p in precisions:
        for col in ("steps/s", "M pairs/s", "/ LAMMPS"):
            table.add_column(f"surfels {p} {col}", justify="right")
    rows = []
    for t in threads:
        row = best[t]
        lj = row["lammps"]
        cells = [str(t), lj["how"] if lj else "-", f"{lj['steps_per_s']:.1f}" if lj else "-",
                 f"{lj['pairs_per_s'] / 1e6:.1f}" if lj else "-"]
        for p in precisions:
            sr = row[f"surfels_{p}"]
            row[f"ratio_{p}"] = sr["pairs_per_s"] / lj["pairs_per_s"] if lj else float("nan")
            cells += [f"{sr['steps_per_s']:.1f}", f"{sr['pairs_per_s'] / 1e6:.1f}",
                      f"{row[f'ratio_{p}']:.2f}" if lj else "-"]
        row["surfels"] = row[f"surfels_{precisions[0]}"]
        row["ratio"] = row[f"ratio_{precisions[0]}"]
        rows.append(row)
        table.add_row(*cells)
    console.print(table)
    if len(threads) > 1:
        t0, t1 = threads[0], threads[-1]
        def speed_up(key):
            return best[t1][key]["steps_per_s"] / best[t0][key]["steps_per_s"]

        ups = [f"surfels {p} {speed_up(f'surfels_{p}'):.2f}" for p in precisions]
        if best[t1]["lammps"] and best[t0]["lammps"]:
            ups.append(f"LAMMPS {speed_up('lammps'):.2f}")
        console.print(f"{t1} / {t0} threads speed-up: " + ", ".join(ups))
    console.print(f"{numba.threading_layer()} layer; " + " -> ".join(loads))
    return rows


# ------------------------------------------------------- two-thread scaling, controlled
def _controls():
    """Three numba loops that measure the machine, not surfels: ``alu`` (a register-only
    dependency chain, latency-bound: scales with the cores a process really gets, SMT
    siblings included), ``simd`` (independent vector multiply-adds on arrays in L1,
    throughput-bound like the pair kernel's block loops: two vCPUs that are SMT
    siblings of one physical core share its vector units and gain little) and ``triad``
    (STREAM's a = b + s c over arrays far beyond the caches: memory bandwidth)."""
    from numba import njit, prange

    @njit(parallel=True, cache=True)
    def simd(n):
        total = 0.0
        for t in prange(64):
            a = np.full(1024, 1.0 + t * 1e-9)
            b = np.full(1024, 0.999999)
            c = np.full(1024, 1e-6)
            for _ in range(n):
                for i in range(1024):
                    a[i] = a[i] * b[i] + c[i]
            total += a.sum()
        return total

    @njit(parallel=True, cache=True)
    def alu(n):
        total = 0.0
        for t in prange(64):
            x = 1.0 + t * 1e-9
            for _ in range(n):
                x = x * 0.999999 + 1e-6
            total += x
        return total

    @njit(parallel=True, cache=True)
    def triad(a, b, c, s):
        for i in prange(a.shape[0]):
            a[i] = b[i] + s * c[i]

    return alu, simd, triad


def scaling_with_controls(n: int = 100_000, threads=(1, 2), repeat: int = 7,
                          steps: int = 10, triad_values: int = 8_000_000,
                          precision: str = "double") -> dict:
    """Speed-up of the pair kernel, the integration and full steps from threads[0] to
    threads[-1] threads, beside three controls timed in the same rounds (``_controls``).

    On a shared machine a second thread gains only what the other tenants leave of the
    second core: the ALU control's speed-up is that share, so the kernel's speed-up over
    the control's says how well surfels itself scales. Each round times every item at
    every thread count in turn; the fastest round of each counts.

    ``triad_values`` is the length of each of the triad's three float64 arrays;
    ``precision`` is the kernel's and the steps' ``Params.precision``.

    Returns:
        {item: {threads: best seconds}} for ``alu``, ``simd``, ``triad``, ``pair kernel``,
        ``integrate`` and ``step``, plus ``load`` (load averages before and after).
    """
    import numba

    from .params import Params
    from .physics.integrate import integrate_sorted
    from .physics.potentials import coefficients, packed_force_buffers
    from .physics.schedule import dynamic_chunks, particle_chunk
    from .physics.simulation import Simulation
    from .physics.sorted_state import SortedState

    alu, simd, triad = _controls()
    big = [np.ones(triad_values) for _ in range(3)]  # 3 x 64 MB by default
    params = Params(precision=precision)
    system = _sphere_for(n)
    sim = Simulation(system.copy(), params)
    sim.step(3)
    nl = sim.neighbor_list
    state = SortedState.gather(sim.system, 1.0, nl.perm, nl.reference)
    coef = coefficients(params)
    none = np.zeros((0, 3))
    load = [os.getloadavg()]

    def kernel():
        return packed_force_buffers(state.pk, nl.offsets, nl.neighbors, coef, sim._ws)[1]

    def integrate():
        buf = kernel()
        pk, vk = state.pk.copy(), state.vk.copy()
        with dynamic_chunks(particle_chunk(system.n)):
            t = time.perf_counter()
            integrate_sorted(pk, vk, state.act, buf.rows, buf.first, buf.where, none, none,
                             state.ref, 2.0, 0.05)
            return time.perf_counter() - t

    def step():
        run = Simulation(system.copy(), params)
        run.step(3)
        t = time.perf_counter()
        run.step(steps)
        return (time.perf_counter() - t) / steps

    def timed(fn):
        t = time.perf_counter()
        fn()
        return time.perf_counter() - t

    items = {"alu": lambda: timed(lambda: alu(300_000)),
             "simd": lambda: timed(lambda: simd(3000)),
             "triad": lambda: timed(lambda: triad(big[0], big[1], big[2], 0.5)),
             "pair kernel": lambda: timed(kernel), "integrate": integrate, "step": step}
    max_threads = numba.config.NUMBA_NUM_THREADS
    best: dict = {k: {} for k in items}
    for _ in range(max(1, repeat)):
        for t in threads:
            numba.set_num_threads(min(t, max_threads))
            for name, fn in items.items():
                fn()  # warm: compile, and the layout for this thread count
                best[name][t] = min(best[name].get(t, float("inf")), fn())
    numba.set_num_threads(max_threads)
    load.append(os.getloadavg())
    best["load"] = load
    best["precision"] = precision
    return best


def print_scaling(best: dict, threads=(1, 2)) -> None:
    """Print ``scaling_with_controls``' figures."""
    import numba

    t0, t1 = threads[0], threads[-1]
    alu_up = best["alu"][t0] / best["alu"][t1]
    print(f"{t1} / {t0} threads, best of the interleaved rounds ({numba.threading_layer()} layer"
          f"{', ' + best['precision'] if 'precision' in best else ''})")
    for name in ("alu", "simd", "triad", "pair kernel", "integrate", "step"):
        up = best[name][t0] / best[name][t1]
        note = "" if name == "alu" else f"  ({up / alu_up:.2f} of the ALU control's)"
        print(f"  {name:12s} {best[name][t0] * 1e3:8.2f} ms -> {best[name][t1] * 1e3:8.2f} ms: "
              f"speed-up {up:.2f}{note}")
    print("  load averages " + " -> ".join(" ".join(f"{x:.2f}" for x in la) for la in best["load"]))
