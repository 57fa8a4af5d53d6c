"""The guard against catapults is counted (issue 17): ``Simulation.limited`` is how many
active particles had a pair force clamped in the last step, ``limited_total`` the sum."""

import numpy as np
import pytest

import surfels as sf
from surfels.params import Params
from surfels.physics import simulation as simulation_module


def squeezed_pair(ratio=0.5):
    return sf.ParticleSystem([[0, 0, 0], [ratio * sf.R11, 0, 0]], [[0, 0, 1]] * 2)


def clamped_particles(system, params):
    """Active particles with a pair whose exact force exceeds the cap (pairwise, numpy)."""
    held = np.zeros(system.n, bool)
    for i in range(system.n):
        for j in range(i + 1, system.n):
            two = system.subset(np.array([i, j]))
            f, _ = sf.forces(two, params.replace(force_cap=1e12))
            if np.linalg.norm(f[0]) > params.force_cap:
                held[[i, j]] = True
    return int(np.sum(held & system.active))


@pytest.mark.parametrize("path", ["sorted", "per-step"])
def test_a_pair_started_at_half_the_spacing_is_counted_and_stays_finite(path):
    # it is no settle: the clamped push still flings the pair 5.9 r(1,1) apart, beyond
    # the cutoff (3 r), where nothing pulls it back
    pair = squeezed_pair(0.5)
    sim = sf.Simulation(pair)
    sim.step(1)
    assert sim.limited == 2 and sim.limited_total == 2
    if path == "sorted":
        sim.step(1999)
    else:
        for _ in range(1999):
            sim.step(1)
    assert np.all(np.isfinite(pair.positions)) and np.all(np.isfinite(pair.velocities))
    assert sim.limited == 0 and sim.limited_total >= 2


def test_the_count_is_the_particles_with_a_clamped_pair():
    s = sf.sphere(4.0)
    rng = np.random.default_rng(3)
    s.positions += rng.normal(0, 0.2 * sf.R11, s.positions.shape)
    s.active[::7] = False
    want = clamped_particles(s, Params())
    assert want > 0
    for path in ("per-step", "sorted"):
        t = s.copy()
        sim = sf.Simulation(t)
        if path == "per-step":
            sim.step(1)
        else:
            sim.hooks = []
            sim._run_sorted(1)
        assert sim.limited == want, path


def test_a_jittered_dense_sphere_runs_2000_steps_counted():
    s = sf.sphere(10.0)
    rng = np.random.default_rng(0)
    s.positions += rng.normal(0, 0.3 * sf.R11, s.positions.shape)
    sim = sf.Simulation(s)
    sim.step(1)
    first = sim.limited
    sim.step(1999)
    assert first > 0 and sim.limited_total > first
    assert np.all(np.isfinite(s.positions)) and np.all(np.isfinite(s.normals))


def test_a_sheet_at_rest_is_never_held_back():
    s = sf.plane(12, 12)
    sim = sf.Simulation(s)
    sim.step(300)
    assert sim.limited_total == 0


def test_sorted_and_per_step_paths_count_the_same():
    a = sf.sphere(5.0)
    rng = np.random.default_rng(3)
    a.positions += rng.normal(0, 0.25 * sf.R11, a.positions.shape)
    b = a.copy()
    sa, sb = sf.Simulation(a), sf.Simulation(b)
    sa.step(30)
    for _ in range(30):
        sb.step(1)
    assert sa.limited_total == sb.limited_total > 0
    np.testing.assert_array_equal(a.positions, b.positions)


def test_the_module_count_sums_every_simulation():
    before = simulation_module.limited_total()
    for _ in range(2):
        sf.Simulation(squeezed_pair(0.5)).step(1)
    assert simulation_module.limited_total() - before == 4
