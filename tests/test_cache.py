"""The kernel cache: one line on stderr from the process that compiles, and a cache
folder that can be written even when the package cannot (issue 20, item 1)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from surfels import _cache

SNIPPET = ("import numpy as np, surfels\n"
           "from surfels.mesh.triangulate import spatial_order\n"
           "spatial_order(np.zeros((4, 3)), 1.0)\n"
           "spatial_order(np.ones((5, 3)), 2.0)\n"
           "print('done')\n")


def _run(cache_dir) -> subprocess.CompletedProcess:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    return subprocess.run([sys.executable, "-c", SNIPPET], env=env, capture_output=True,
                          text=True, timeout=600)


def test_the_compiling_process_says_so_once_and_the_next_one_is_silent(tmp_path):
    first = _run(tmp_path / "cache")
    assert first.returncode == 0, first.stderr
    assert first.stderr.count(_cache.MESSAGE) == 1, first.stderr
    assert "first run only" in _cache.MESSAGE and first.stdout.strip() == "done"
    assert any(p.suffix == ".nbi" for p in (tmp_path / "cache").rglob("*"))
    second = _run(tmp_path / "cache")
    assert second.returncode == 0 and _cache.MESSAGE not in second.stderr, second.stderr


def test_fallback_when_neither_the_package_nor_the_user_folder_can_be_written(tmp_path):
    pkg, user = str(tmp_path / "pkg"), str(tmp_path / "user")
    everything = lambda folder: True  # noqa: E731
    assert _cache.fallback_cache_dir(pkg, user, everything) is None
    only_user = lambda folder: not folder.startswith(pkg)  # noqa: E731
    assert _cache.fallback_cache_dir(pkg, user, only_user) is None   # numba's user folder
    nothing = lambda folder: False  # noqa: E731
    tmp = _cache.fallback_cache_dir(pkg, user, nothing)
    assert tmp is not None and os.path.basename(tmp).startswith("surfels-numba-")
    assert _cache.writable(str(tmp_path / "new" / "folder"))
    (tmp_path / "file").write_text("x")
    assert not _cache.writable(str(tmp_path / "file" / "sub"))   # under a file: no


def _read_only_runner(tmp_path):
    """A copy of the surfels package that this process cannot write, and the command prefix
    that runs Python against it (root ignores permission bits, so as root the child runs
    without CAP_DAC_OVERRIDE). Skips where neither can be had."""
    import shutil

    site = tmp_path / "site"
    shutil.copytree(os.path.dirname(_cache.__file__), site / "surfels",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for folder, dirs, files in os.walk(site):
        for name in files:
            os.chmod(os.path.join(folder, name), 0o444)
        os.chmod(folder, 0o555)
    prefix = []
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("root without setpriv: the package copy cannot be made read-only")
        prefix = ["setpriv", "--bounding-set=-dac_override,-dac_read_search"]
    probe = subprocess.run(prefix + [sys.executable, "-c",
                                     f"open({str(site / 'surfels' / 'probe')!r}, 'w')"],
                           capture_output=True, text=True)
    if probe.returncode == 0:
        pytest.skip("the package copy stayed writable (permissions not enforced here)")
    return site, prefix


def _run_read_only(site, prefix, xdg, tmpdir) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(site), XDG_CACHE_HOME=str(xdg), TMPDIR=str(tmpdir),
               NUMBA_DEBUG_CACHE="1", PYTHONDONTWRITEBYTECODE="1")
    return subprocess.run(prefix + [sys.executable, "-c", SNIPPET], env=env, cwd=str(tmpdir),
                          capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("user_folder", ["writable", "read-only"])
def test_a_read_only_package_caches_elsewhere_and_the_next_process_loads_it(tmp_path,
                                                                            user_folder):
    """Item 1 end to end: the kernels of a package that cannot be written are cached in the
    user's folder (or, where that cannot be written either, in $TMPDIR/surfels-numba-<uid>),
    and a second process loads them from there without compiling."""
    site, prefix = _read_only_runner(tmp_path)
    xdg, tmpdir = tmp_path / "xdg", tmp_path / "tmpdir"
    tmpdir.mkdir()
    if user_folder == "read-only":
        xdg.mkdir()
        os.chmod(xdg, 0o555)
        expected = tmpdir / f"surfels-numba-{os.getuid()}"
    else:
        expected = xdg / "numba"
    try:
        first = _run_read_only(site, prefix, xdg, tmpdir)
        second = _run_read_only(site, prefix, xdg, tmpdir)
    finally:
        os.chmod(xdg, 0o755) if xdg.exists() else None
    assert first.returncode == 0 and first.stdout.strip().endswith("done"), first.stderr
    assert first.stderr.count(_cache.MESSAGE) == 1, first.stderr
    assert "[cache] data saved to" in first.stdout
    assert not list(site.rglob("__pycache__"))                       # nothing in the package
    indexes = [p for p in expected.rglob("*.nbi") if p.name.startswith("triangulate.")]
    assert indexes, sorted(str(p) for p in tmp_path.rglob("*.nbi"))
    assert second.returncode == 0 and _cache.MESSAGE not in second.stderr, second.stderr
    loaded = [line for line in second.stdout.splitlines()
              if "[cache] data loaded from" in line and "triangulate." in line]
    assert loaded and all(str(expected) in line for line in loaded), second.stdout
    assert "[cache] data saved to" not in second.stdout                   # no recompilation
