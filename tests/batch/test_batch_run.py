"""``surfels batch`` on real Dask clusters of 2 worker processes (issue 19's acceptance):
six jobs, one of them malformed; a re-run; a worker killed in the middle of a job."""

from __future__ import annotations

import csv
import os
import re
import signal
import threading
import time

import numpy as np
import pytest
import trimesh

import surfels

distributed = pytest.importorskip("distributed")

from surfels.batch import load_jobs, run_batch, summary_table  # noqa: E402
from surfels.batch.cluster import cores  # noqa: E402
from surfels.batch.execute import RECORD, WORK_TAG, read_record  # noqa: E402

#: Small morphs that converge in a few seconds (about 600 iterations).
MORPHS = ("sphere:radius=3 torus:major=3,minor=1.5 -e 0.3",
          "sphere:radius=3 sphere:radius=3.5 -e 0.3")


@pytest.fixture(scope="module")
def cluster():
    """An existing cluster (what --scheduler points at): 2 one-thread worker processes."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=50,
                                  env={"NUMBA_NUM_THREADS": "1"}) as c:
        yield c


def _inputs(folder):
    trimesh.creation.icosphere(2, radius=5.0).export(folder / "ball.obj")
    i, j, k = np.ogrid[:24, :24, :24]
    np.save(folder / "blob.npy", (((i - 12) ** 2 + (j - 12) ** 2 + (k - 12) ** 2) < 64)
            .astype(np.float32))
    surfels.save(surfels.sphere(4.0), folder / "ball.ply")
    (folder / "broken.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")


def _six_jobs(folder):
    _inputs(folder)
    text = (
        '[[job]]\nname = "mesh-ball"\nkind = "sample"\nargs = "ball.obj ball.ply -s 1 -q"\n'
        '[[job]]\nname = "volume-blob"\nkind = "sample"\nargs = "blob.npy blob.ply -k 2 -q"\n'
        f'[[job]]\nname = "to-torus"\nkind = "morph"\nargs = "{MORPHS[0]} --out fr -n 200 -q"\n'
        f'[[job]]\nname = "to-sphere"\nkind = "morph"\nargs = "{MORPHS[1]} --out fr -n 200 -q"\n'
        '[[job]]\nname = "picture"\nkind = "render"\nargs = "ball.ply --out ball.png -s 80x60"\n'
        '[[job]]\nname = "broken"\nkind = "sample"\nargs = "broken.ply b.ply"\n')
    (folder / "jobs.toml").write_text(text)
    return folder / "jobs.toml"


def _no_work_folders(root):
    return not [p for p in root.rglob("*") if WORK_TAG in p.name or ".old-" in p.name]


def test_six_jobs_five_done_one_failed_then_a_rerun_skips_the_five(tmp_path, cluster):
    jobs_file = _six_jobs(tmp_path)
    res = run_batch(jobs_file, scheduler=cluster.scheduler_address)
    by = {r["name"]: r for r in res.records}
    assert [r["status"] for r in res.records] == ["done"] * 5 + ["failed"]
    err = by["broken"]["error"]
    assert err.startswith("error: ") and "broken.ply" in err and "\n" not in err
    root = tmp_path / "jobs"
    rows = list(csv.DictReader(open(res.summary)))
    assert res.summary == root / "summary.csv" and len(rows) == 6
    assert {r["name"]: r["status"] for r in rows}["broken"] == "failed"
    assert [r["error"] for r in rows if r["name"] == "broken"] == [err]
    # outputs in each job's folder, the figures are what the files hold
    for name, out in (("mesh-ball", "ball.ply"), ("volume-blob", "blob.ply")):
        n = surfels.load(root / name / out).n
        assert n > 20 and by[name]["figures"]["particles"] == n
    for name in ("to-torus", "to-sphere"):
        frames = sorted((root / name / "fr").glob("frame_*.ply"))
        assert by[name]["figures"]["converged"] is True
        assert by[name]["figures"]["frames"] == len(frames) >= 2
        assert surfels.load(root / name / "fr" / "final.ply").n == by[name]["figures"]["particles"]
    assert (root / "picture" / "ball.png").stat().st_size > 0
    assert by["picture"]["figures"]["particles"] == surfels.load(tmp_path / "ball.ply").n
    assert [p.name for p in (root / "broken").iterdir()] == [RECORD]
    for r in res.records:
        assert r["surfels"] == surfels.__version__ and r["seconds"] > 0 and len(r["key"]) == 64
        assert r["numba_threads"] == max(1, cores() // 2)       # 2 workers share the cores
    assert by["mesh-ball"]["input_files"] == [str(tmp_path / "ball.obj")]
    assert _no_work_folders(tmp_path)
    table = summary_table(res)
    assert table.row_count == 6

    # a re-run (on a LocalCluster of its own) skips the five, retries the failed one
    stamps = {p: p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()
              and "broken" not in str(p) and p.name != "summary.csv"}
    again = run_batch(jobs_file, workers=2)
    assert [r["status"] for r in again.records] == ["skipped"] * 5 + ["failed"]
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps     # nothing rewritten
    assert again.records[-1]["error"] == err

    # --force redoes them; a changed input redoes its job only
    st = os.stat(tmp_path / "ball.ply")
    os.utime(tmp_path / "ball.ply", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    third = run_batch(load_jobs(jobs_file)[4:5], scheduler=cluster.scheduler_address)
    assert [r["status"] for r in third.records] == ["done"]
    assert read_record(root / "picture")["key"] != by["picture"]["key"]


def test_a_worker_killed_mid_job_reruns_it_and_leaves_no_partial_files(tmp_path, cluster):
    (tmp_path / "jobs.toml").write_text(
        f'[[job]]\nname = "victim"\nkind = "morph"\nargs = "{MORPHS[0]} --out fr -n 20 -q"\n')
    root = tmp_path / "jobs"
    killed, seen = [], []

    def kill_first_attempt():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not killed:
            for p in (root.glob(f".victim{WORK_TAG}*") if root.is_dir() else []):
                frames = list(p.glob("fr/frame_*.ply"))
                if frames:       # the job is writing its frames: kill its worker
                    seen.append(p)
                    pid = int(re.search(r"-(\d+)-[0-9a-f]{6}$", p.name).group(1))
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    return
            time.sleep(0.02)

    watcher = threading.Thread(target=kill_first_attempt, daemon=True)
    watcher.start()
    res = run_batch(tmp_path / "jobs.toml", scheduler=cluster.scheduler_address, retries=2)
    watcher.join(5)
    assert killed, "the job was never seen running"
    rec = res.records[0]
    assert rec["status"] == "done" and rec["pid"] != killed[0]      # rerun elsewhere
    frames = sorted((root / "victim" / "fr").glob("frame_*.ply"))
    assert rec["figures"]["frames"] == len(frames) and (root / "victim" / "fr" / "final.ply").exists()
    assert sorted(p.name for p in (root / "victim").iterdir()) == ["fr", RECORD]
    assert not seen[0].exists() and _no_work_folders(tmp_path)      # the killed attempt's went


def test_parallel_frames_are_the_serial_render_and_in_order(tmp_path, cluster):
    from typer.testing import CliRunner

    from surfels.cli import app

    (tmp_path / "fr").mkdir()
    for k in range(5):   # growing, moving spheres: one camera must hold them all
        surfels.save(surfels.sphere(3.0 + k, center=(2.0 * k, 0, 0)),
                     tmp_path / "fr" / f"frame_{k}.ply")
    pattern = str(tmp_path / "fr" / "frame_*.ply")
    common = ["--size", "96x72", "-c", "curvature", "-q"]
    serial = CliRunner().invoke(app, ["render", pattern, "--out", str(tmp_path / "s.png"), *common])
    par = CliRunner().invoke(app, ["render", pattern, "--out", str(tmp_path / "p.png"), *common,
                                   "--scheduler", cluster.scheduler_address])
    assert serial.exit_code == 0 and par.exit_code == 0, par.output
    for k in range(5):
        assert (tmp_path / f"s_{k:04d}.png").read_bytes() == (tmp_path / f"p_{k:04d}.png").read_bytes()
    import imageio.v3 as iio

    sizes = [np.count_nonzero(iio.imread(tmp_path / f"p_{k:04d}.png").min(axis=2) < 250)
             for k in range(5)]
    assert sizes == sorted(sizes) and sizes[0] < sizes[-1]     # encoded in frame order
    movie = CliRunner().invoke(app, ["render", pattern, "--out", str(tmp_path / "m.mp4"), *common,
                                     "--scheduler", cluster.scheduler_address, "--mesh"])
    assert movie.exit_code == 0 and "5 frames" in movie.output
    import imageio_ffmpeg

    assert imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "m.mp4"))[0] == 5


def test_parallel_frames_default_to_the_particles_own_colors_like_the_serial_render(tmp_path,
                                                                                    cluster):
    """render_parallel's default color is the serial render's ``auto``: colored frames
    are drawn in their own colors (it was ``system``: the palette, colors ignored)."""
    from surfels.batch.frames import render_parallel

    files = []
    for k in range(3):   # red turning blue, as a color morph's frames
        s = surfels.sphere(3.0)
        s.set_colors([1.0 - 0.5 * k, 0.0, 0.5 * k])
        files.append(tmp_path / f"frame_{k}.ply")
        surfels.save(s, files[-1])
    serial = surfels.render_animation(files, tmp_path / "s.png", size=(64, 48))
    with distributed.Client(cluster) as c:
        par = render_parallel(c, files, tmp_path / "p.png", size=(64, 48))
        palette = render_parallel(c, files, tmp_path / "q.png", size=(64, 48), color="system")
    for a, b, q in zip(serial, par, palette):
        assert a.read_bytes() == b.read_bytes()
        assert a.read_bytes() != q.read_bytes()
    import imageio.v3 as iio

    first, last = iio.imread(par[0]).astype(int), iio.imread(par[-1]).astype(int)
    assert (first[..., 0] - first[..., 2]).max() > 100 and (last[..., 2] - last[..., 0]).max() > 100


def test_the_cli_prints_the_summary_and_exits_1_when_a_job_failed(tmp_path, cluster):
    from typer.testing import CliRunner

    from surfels.cli import app

    surfels.save(surfels.sphere(4.0), tmp_path / "ball.ply")
    (tmp_path / "j.csv").write_text('name,kind,args\npic,render,"ball.ply --out b.png -s 40x30"\n'
                                    'nope,mesh,"absent.ply m.obj"\n')
    args = ["batch", str(tmp_path / "j.csv"), "--scheduler", cluster.scheduler_address, "-q"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 1
    assert "1 of 2 jobs failed" in res.output and "1 done" in res.output
    rows = {r["name"]: r for r in csv.DictReader(open(tmp_path / "j" / "summary.csv"))}
    assert rows["nope"]["status"] == "failed" and "absent.ply: no such file" in rows["nope"]["error"]
    assert (tmp_path / "j" / "pic" / "b.png").is_file() and rows["pic"]["status"] == "done"
    res = CliRunner().invoke(app, args[:2] + ["--workers", "2", "--scheduler", "tcp://x:1"])
    assert res.exit_code == 2 and "not both" in res.output


def test_running_counts_what_the_workers_run_not_what_they_queue(cluster):
    from surfels.batch.runner import _running

    with distributed.Client(cluster) as c:
        fs = [c.submit(time.sleep, 1.5, key=f"nap-{k}", pure=False) for k in range(3)]
        deadline = time.monotonic() + 30
        while sum(len(v) for v in c.processing().values()) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _running(c, {f.key for f in fs}) == 2            # 2 one-thread workers
        assert _running(c, {"other"}) == 0
        distributed.wait(fs)
        assert _running(c, {f.key for f in fs}) == 0
