"""The benchmark beside LAMMPS: finding lmp, reading its log, and running without it."""

import os
import stat

import pytest

from surfels import bench

FAKE_LMP = """#!/bin/sh
# stands in for LAMMPS: answers -h, and writes a log as lmp -in in.lj -log FILE does
if [ "$1" = "-h" ]; then printf 'Installed packages:\\n\\nKSPACE MOLECULE\\n\\nList\\n'; exit 0; fi
grep -q "run 200" in.lj || exit 3
cat > log.lammps <<'LOG'
Loop time of 4 on 1 procs for 200 steps with 32000 atoms
Total # of neighbors = 1199821
Loop time of 0.01 on 1 procs for 0 steps with 32000 atoms
Total # of neighbors = 881862
LOG
"""


@pytest.fixture
def fake_lmp(tmp_path, monkeypatch):
    path = tmp_path / "lmp"
    path.write_text(FAKE_LMP)
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    return str(path)


def test_run_lammps_reads_the_timed_loop_and_the_in_cutoff_pairs(fake_lmp):
    assert bench.find_lammps() == fake_lmp
    out = bench.run_lammps(fake_lmp, 1)
    assert out["loop_s"] == 4.0 and out["atoms"] == 32000
    assert out["pairs"] == 881862  # the skin-free recount, not the listed 1199821
    assert out["steps_per_s"] == pytest.approx(50.0)
    assert out["pairs_per_s"] == pytest.approx(881862 * 50.0)


def test_run_lammps_reports_a_failed_run(fake_lmp):
    out = bench.run_lammps(fake_lmp, 1, steps=7)  # the fake refuses anything but 200 steps
    assert "error" in out and "exit 3" in out["error"]


def test_vs_lammps_without_lammps_says_how_to_install_and_runs_surfels(monkeypatch, capsys):
    monkeypatch.setattr(bench, "find_lammps", lambda: None)
    rows = bench.run_vs_lammps(n=300, steps=2, threads=(1,), rounds=1)
    out = capsys.readouterr().out
    assert "apt-get install -y lammps" in out
    assert rows[0]["lammps"] is None and rows[0]["surfels"] is rows[0]["surfels_double"]
    for p in ("double", "mixed"):
        assert rows[0][f"surfels_{p}"]["steps_per_s"] > 0
        assert rows[0][f"surfels_{p}"]["pairs"] > 1000


def test_vs_lammps_ratio_is_the_pair_rates_ratio(fake_lmp):
    rows = bench.run_vs_lammps(n=300, steps=2, threads=(1,), rounds=1, precisions=("mixed",))
    row = rows[0]
    assert row["lammps"]["pairs_per_s"] == pytest.approx(881862 * 50.0)
    assert row["ratio_mixed"] == pytest.approx(row["surfels_mixed"]["pairs_per_s"] / (881862 * 50.0))


def test_scaling_with_controls_times_every_item_at_every_thread_count(capsys):
    best = bench.scaling_with_controls(n=300, threads=(1,), repeat=1, steps=2,
                                       triad_values=100_000)
    for name in ("alu", "simd", "triad", "pair kernel", "integrate", "step"):
        assert best[name][1] > 0
    bench.print_scaling(best, threads=(1,))
    out = capsys.readouterr().out
    for name in ("alu", "pair kernel", "step"):
        assert name in out
