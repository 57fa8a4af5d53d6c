"""The kernel cache: one line on stderr from the process that compiles, and a cache
folder that can be written even when the package cannot (issue 20, item 1)."""

from __future__ import annotations

import os
import subprocess
import sys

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
