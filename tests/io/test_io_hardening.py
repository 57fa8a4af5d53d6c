"""Readers refuse what is not a regular file before reading; bodies that hold more than
their header declares are errors; sizes are computed without overflow; atomic writes
leave nothing behind on SIGTERM and clean a dead writer's temp file (issue 21)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import surfels
from surfels.errors import FileFormatError, SurfelsError
from surfels.io.atomic import atomic_path, clean_stale
from surfels.io.meshes import ply_has_faces, read_mesh, read_points
from surfels.io.paths import regular_file
from surfels.io.volumes import read_volume


def _readers():
    return [surfels.load, read_mesh, read_points, read_volume, ply_has_faces]


@pytest.mark.parametrize("kind", ["folder", "fifo", "device", "link to a device"])
def test_every_reader_refuses_special_files_before_reading(kind, tmp_path):
    path = {"folder": tmp_path / "d.ply", "fifo": tmp_path / "f.ply",
            "device": "/dev/zero", "link to a device": tmp_path / "zero.ply"}[kind]
    if kind == "folder":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)  # opening it for reading would block forever
    elif kind == "link to a device":
        os.symlink("/dev/zero", path)  # issue 21: MESH "zero.ply" grew to 3-5 GB
    what = {"folder": "a folder", "fifo": "a named pipe", "device": "a character device",
            "link to a device": "a character device"}[kind]
    for reader in _readers():
        if reader is read_volume and kind == "folder":
            continue  # a folder of TIFF slices is a volume
        with pytest.raises(FileFormatError, match=f"is {what}"):
            reader(path)


def test_regular_file_names_what_is_wrong(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        regular_file(tmp_path / "nope")
    with pytest.raises(FileFormatError, match="a parent is not a folder"):
        (tmp_path / "f").write_text("x")
        regular_file(tmp_path / "f" / "g")
    (tmp_path / "big").write_bytes(b"x" * 100)
    with pytest.raises(FileFormatError, match="100 bytes, more than the 10"):
        regular_file(tmp_path / "big", "header", max_bytes=10)
    assert regular_file(tmp_path / "big") == tmp_path / "big"


@pytest.mark.parametrize("ascii", [True, False])
def test_a_header_that_declares_fewer_rows_than_the_body_holds_is_an_error(ascii, tmp_path):
    # issue 21: a header claiming 50 vertices over 117 rows loaded 50 silently
    s = surfels.sphere(4.0)
    surfels.save(s, tmp_path / "a.ply", ascii=ascii)
    data = (tmp_path / "a.ply").read_bytes().replace(f"element vertex {s.n}".encode(),
                                                      b"element vertex 50")
    (tmp_path / "b.ply").write_bytes(data)
    with pytest.raises(FileFormatError, match="header declares"):
        surfels.load(tmp_path / "b.ply")
    (tmp_path / "c.ply").write_bytes((tmp_path / "a.ply").read_bytes() + b"\n")
    assert surfels.load(tmp_path / "c.ply").n == s.n  # a trailing newline is no extra data


def test_a_list_valued_coordinate_is_an_error(tmp_path):
    (tmp_path / "l.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar float x\nproperty float y\n"
        "property float z\nend_header\n2 1 2 0 0\n")
    with pytest.raises(FileFormatError, match="'x' is a list"):
        surfels.load(tmp_path / "l.ply")


def test_out_of_range_values_in_a_ply_are_errors(tmp_path):
    for positions, sizes, match in (([[3e38, 0, 0]], [1.0], "coordinate limit"),
                                    ([[0.0, 0, 0]], [1e-38], "sizes must be")):
        p = tmp_path / "v.ply"
        p.write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                     "property float z\nproperty float size\nend_header\n"
                     f"{positions[0][0]} 0 0 {sizes[0]}\n")
        with pytest.raises(FileFormatError, match=match):
            surfels.load(p)


def test_raw_and_npy_sizes_cannot_overflow_or_lie(tmp_path):
    raw = tmp_path / "x.raw"
    raw.write_bytes(b"\0" * 8)
    with pytest.raises(FileFormatError, match=r"needs 1329227995784915872903807060280344576"):
        read_volume(raw, shape=(2 ** 40,) * 3, dtype="uint8")  # was "needs -4 bytes"
    np.save(tmp_path / "v.npy", np.zeros((4, 4, 4)))
    data = (tmp_path / "v.npy").read_bytes().replace(b"(4, 4, 4)", b"(4, 4, 9)")
    (tmp_path / "w.npy").write_bytes(data)
    with pytest.raises(FileFormatError, match=r"declares shape \(4, 4, 9\)"):
        read_volume(tmp_path / "w.npy")


def test_atomic_write_refuses_special_targets(tmp_path):
    os.mkfifo(tmp_path / "pipe.ply")
    with pytest.raises(SurfelsError, match="named pipe"):
        surfels.save(surfels.plane(2, 2), tmp_path / "pipe.ply")
    with pytest.raises(SurfelsError, match="folder"):
        surfels.save(surfels.plane(2, 2), tmp_path)


def test_a_dead_writers_temp_file_is_recognised_and_cleaned(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    stale = tmp_path / f".out.ply.surfels-{dead}-abcd1234.ply"
    stale.write_bytes(b"half a file")
    mine = tmp_path / f".out.ply.surfels-{os.getpid()}-abcd1234.ply"  # a live writer's
    mine.write_bytes(b"being written")
    other = tmp_path / ".out.ply.XYZ.ply"  # not ours: never touched
    other.write_bytes(b"?")
    assert clean_stale(tmp_path) == [stale]
    assert mine.exists() and other.exists()
    mine.unlink()
    stale.write_bytes(b"again")
    surfels.save(surfels.plane(2, 2), tmp_path / "out.ply")  # the next write cleans it
    assert not stale.exists() and surfels.load(tmp_path / "out.ply").n == 4


def test_an_exception_inside_the_write_removes_the_temp_file(tmp_path):
    (tmp_path / "t.ply").write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(tmp_path / "t.ply") as tmp:
            tmp.write_text("new, half")
            raise RuntimeError("crash")
    assert (tmp_path / "t.ply").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["t.ply"]


_WRITER = textwrap.dedent("""
    import sys, numpy as np, surfels
    n = int(sys.argv[2])
    rng = np.random.default_rng(0)
    big = surfels.ParticleSystem(rng.uniform(-100, 100, (n, 3)), rng.normal(size=(n, 3)))
    surfels.save(big.subset(np.arange(1000)), sys.argv[1])
    print("old written", flush=True)
    while True:
        surfels.save(big, sys.argv[1])
""")


@pytest.mark.timeout(600)
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_kill_during_a_2m_particle_save(sig, tmp_path):
    # issue 21 acceptance: the old file is intact; SIGTERM (and SIGINT, Ctrl-C) leave no temp
    # file, SIGKILL's is removed by the next save
    target = tmp_path / "big.ply"
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(target), "2000000"],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "old written"
    deadline = time.monotonic() + 300
    while not any(".surfels-" in p.name for p in tmp_path.iterdir()):
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.01)
    time.sleep(0.05)  # well inside the 56 MB write
    proc.send_signal(sig)
    assert proc.wait(60) == -sig
    old = surfels.load(target)
    assert old.n in (1000, 2_000_000)  # complete: the old file, or a finished new one
    temps = [p for p in tmp_path.iterdir() if ".surfels-" in p.name]
    if sig != signal.SIGKILL:
        assert temps == []
    surfels.save(surfels.plane(2, 2), tmp_path / "big.ply")
    assert [p.name for p in tmp_path.iterdir()] == ["big.ply"]
