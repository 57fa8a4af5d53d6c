"""The serial and parallel builds of the twin kernels (surfels._jit) agree bit for bit."""

import numpy as np
import pytest
from numba import prange

import surfels as sf
from surfels import _jit
from surfels.params import Params
from surfels.physics.neighbors import sorted_half_list
from surfels.render import raster

from mixed_sphere import jittered_mixed_sphere


@pytest.fixture
def build(monkeypatch):
    """Force every twin to one build: build("serial") / build("parallel")."""
    def use(which):
        monkeypatch.setattr(_jit.Twin, "at", lambda self, n: getattr(self, which))
    return use


def _twin_of_square(min_parallel=10):
    def square_all(x, out):
        for i in prange(x.shape[0]):
            out[i] = x[i] * x[i]
    return _jit.Twin(square_all, size=lambda x, out: x.shape[0], min_parallel=min_parallel)


def test_the_parallel_build_runs_for_big_problems_on_several_threads_only(monkeypatch):
    t = _twin_of_square(min_parallel=10)
    monkeypatch.setattr(_jit.numba, "get_num_threads", lambda: 2)
    assert t.at(9) is t.serial and t.at(10) is t.parallel and t.at(10**6) is t.parallel
    monkeypatch.setattr(_jit.numba, "get_num_threads", lambda: 1)
    assert t.at(10**6) is t.serial
    x = np.arange(12.0)
    out = np.zeros(12)
    t(x, out)
    np.testing.assert_array_equal(out, x * x)
    assert t.serial.signatures and not t.parallel.signatures  # one thread: never compiled


def test_the_serial_build_has_cache_files_of_its_own():
    # numba keys a kernel's cache entries by signature and bytecode, not by options:
    # sharing the name, the serial build could load the parallel build's machine code
    t = raster.resolve
    assert t.serial.targetoptions.get("parallel") is not True
    assert t.parallel.targetoptions["parallel"] is True
    assert t.serial.py_func.__qualname__ != t.parallel.py_func.__qualname__
    assert t.serial.py_func.__code__ is t.parallel.py_func.__code__


def _run(precision, hooked):
    s, f, g = jittered_mixed_sphere(seed=3)
    sim = sf.Simulation(s, Params(precision=precision))
    if hooked:  # a hook: the per-step path on the system itself (integrate_buffers)
        sim.hooks.append(lambda sim: None)
    sim.add_force(f, g)
    sim.step(60)
    return (s.positions, s.normals, s.velocities, s.normal_velocities,
            np.array([sim.last_energy]))


@pytest.mark.parametrize("precision", ["double", "mixed"])
@pytest.mark.parametrize("hooked", [False, True])
def test_both_builds_step_to_the_same_floats(build, precision, hooked):
    build("serial")
    a = _run(precision, hooked)
    build("parallel")
    b = _run(precision, hooked)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("case", ["dense", "hashed", "classes"])
def test_both_builds_list_the_same_neighbors(build, case):
    rng = np.random.default_rng(5)
    pos = rng.uniform(-8, 8, (600, 3))
    sizes = np.ones(600)
    if case == "classes":  # sizes 1..16: size classes, pairs across their grids
        sizes = 2.0 ** rng.integers(0, 5, 600)
    lists = []
    for which in ("serial", "parallel"):
        build(which)
        lists.append(sorted_half_list(pos, sizes, 3.0, 0.1, force_hash=case == "hashed"))
    for x, y in zip(*lists):
        np.testing.assert_array_equal(x, y)


def test_both_builds_draw_and_mesh_the_same(build):
    s, _, _ = jittered_mixed_sphere(seed=3)
    sf.Simulation(s).step(100)
    out = []
    for which in ("serial", "parallel"):
        build(which)
        mesh = sf.triangulate(s)
        image = sf.render_frame([s], size=(96, 64), supersample=2)
        shaded = sf.render_frame(size=(96, 64), mesh=mesh, mesh_mode="both")
        out.append((mesh.faces, image, shaded))
    for x, y in zip(*out):
        np.testing.assert_array_equal(x, y)
    assert out[0][0].shape[0] > 100 and out[0][1].std() > 0 and out[0][2].std() > 0
